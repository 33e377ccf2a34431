"""P control as the paper uses it: a constant proportional gain, I and D set to zero (the
default); optionally with velocity damping during the approach.

The law runs on the stage controller (the host sends the target, gain and force limit):
F = clip(K_p (x_target - x_measured) - K_d v_measured, -F_max, F_max), until the stage rests.
With K_d = 0 (the paper) a long move arrives at the force limit's top speed and overshoots
(68 um on a 1 mm move of the paper stage) before it comes back; K_d near critical damping of
the loop, 2 sqrt(K_p M) - c (``damping: auto``), brakes before the target instead (7 um).
The device applies K_d only while |K_p e| exceeds F_max, on the approach: near the target the
law is the paper's P, which stalls once (with damping there a stage crawls to the stall in
stick-slip steps; paper-macro took the whole 60 s timeout).  Not the default: the P phase of a
1 mm move takes 3.6 s instead of 5.5 s, but it ends nearer the target (0.3 um instead of 1.5),
where pulses are slower, and the positioning as a whole is not faster.  A friction-
limited stage stalls with |e| < F_s / K_p: the steady error the pulses must remove.

The default approach brakes instead (issue 15; the curve itself is ``braked`` in
backends/base.py): the force follows sqrt(2 a (|e| - d)) down where the stage is faster than
it, so a long move runs at the force limit and stops a standoff d short of the target, never
past it (1 mm: 2.65 s instead of 5.5 s); the pulses then start from d, the same way.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PControl:
    gain_N_per_m: float
    max_force_N: float
    rate_Hz: float = 200.0
    timeout_s: float = 60.0
    damping_Ns_per_m: float = 0.0     # F = clip(K e - D v): D = 0 is the paper's law
    # the approach's braking curve (backends/base.py, Brake): deceleration 0 is none, the
    # paper's law
    brake_m_per_s2: float = 0.0
    brake_gain_Ns_per_m: float = 0.0
    brake_standoff_m: float = 0.0
