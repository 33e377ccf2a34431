"""Quantities derived from a stage profile: the scales the relative spec forms refer to and the
derived defaults ("auto").  Each is a closed form of the profile's own numbers; the README
lists them with the paper stage's values.

* sensor step: the quantiser's step, else its noise, else 10 nm (an ideal sensor);
* settling time constant tau: the slowest of the mechanical time constant M / c, the
  pre-sliding creep 1 / alpha, the spring-back of the contact to 10 %, ln(10) (c + c_s) /
  (k1 + k2), and 20 sensor samples (paper stage: 1 s, the creep; the spring-back 0.99 s);
* vmax: the speed at which viscous friction takes the force limit beyond Coulomb friction,
  (F_max - F_c) / c (without viscous friction: the speed reached over the travel at amax);
* amax: (F_max - F_c) / M;  vtop: min(vmax, sqrt(amax travel)), the fastest on the travel;
* pulse reach: eq. (2), X = b t^2, at half the longest adaptive pulse: the distance below
  which pulses alone finish a move (the P threshold; paper stage: 2.97 um, the paper's 3 um);
* P gain: the static friction over 0.9 of the P threshold, so the P loop's stall band
  F_s / K_p lies inside the pulses' reach (paper stage: 1.03e8 N/m, the paper's 1e8 N/m),
  at most 0.25 M rate^2 so the sampled loop stays stable; the P rate is the paper's 200 Hz,
  raised up to the sensor's rate where the gain needs it;
* pulse widths: the shortest moves 0.12 sensor step by eq. (2) (2.0 ms on the paper stage),
  the longest is 0.26755 M / c (200 ms), where viscous friction starts to bend eq. (2).
"""

from __future__ import annotations

import math

from nanopos_cli.config.profile import StageProfile
from nanopos_cli.physics import pulse as closed

IDEAL_SENSOR_STEP_M = 10e-9   # the step of an ideal sensor (no quantiser, no noise): the
                              # paper's interferometer step
STALL_FRACTION = 0.9          # the P stall band as a fraction of the P threshold


def sensor_step_m(p: StageProfile) -> float:
    return p.sensor.resolution or p.sensor.noise_rms or IDEAL_SENSOR_STEP_M


def mechanical_time_s(p: StageProfile) -> float:
    """M / c: the time constant of sliding (paper stage 0.75 s); without viscous friction,
    the time the force limit takes to cross the travel."""
    if p.friction.viscous > 0:
        return p.mass / p.friction.viscous
    travel = p.limits.travel_max - p.limits.travel_min
    return math.sqrt(2 * travel / max(max_acceleration(p), 1e-12))


def settling_time_s(p: StageProfile) -> float:
    ps = p.presliding
    c = p.friction.viscous + (ps.damping if ps else 0.0)
    mech = p.mass / c if c > 0 else 0.0
    creep = 1.0 / ps.alpha if ps and ps.alpha > 0 else 0.0
    # a pulse's elastic deformation springs back through the damping: to 10 % in
    # ln(10) (c + c_s) / (k1 + k2) (0.99 s on the paper stage)
    spring_back = math.log(10) * c / (ps.k1 + ps.k2) if ps else 0.0
    return max(mech, creep, spring_back, 20.0 / p.sensor.sample_rate)


def max_acceleration(p: StageProfile) -> float:
    return max(p.limits.max_force - p.friction.coulomb, 0.0) / p.mass


def max_speed(p: StageProfile) -> float:
    excess = max(p.limits.max_force - p.friction.coulomb, 0.0)
    if p.friction.viscous > 0:
        return excess / p.friction.viscous
    return math.sqrt(2 * max_acceleration(p) * (p.limits.travel_max - p.limits.travel_min))


def top_speed(p: StageProfile) -> float:
    """The fastest the stage gets on its travel: vmax, or less where the force limit's
    acceleration over the whole travel does not reach it (sqrt(amax travel))."""
    travel = p.limits.travel_max - p.limits.travel_min
    return min(max_speed(p), math.sqrt(max_acceleration(p) * travel))


def pulse_reach_m(b_m_per_s2: float, max_width_s: float) -> float:
    """The P threshold: eq. (2)'s displacement at half the longest pulse."""
    return b_m_per_s2 * (0.5 * max_width_s) ** 2


def p_gain(static_N: float, p_threshold_m: float) -> float:
    return static_N / (STALL_FRACTION * p_threshold_m)


MIN_WIDTH_STEPS = 0.12        # the shortest adaptive pulse moves this many sensor steps (eq. 2)
MAX_WIDTH_TAU = 0.26755       # the longest adaptive pulse, in mechanical time constants M / c
P_RATE_HZ = 200.0             # the P loop's rate (the paper's), raised where the gain needs it
P_GAIN_MARGIN = 0.25          # K T^2 / M at most this: the sampled P loop stays stable


def min_pulse_width(p: StageProfile, b: float) -> float:
    """eq. (2)'s width for a move of MIN_WIDTH_STEPS sensor steps, not below the limit."""
    return max(p.limits.min_width, math.sqrt(MIN_WIDTH_STEPS * sensor_step_m(p) / b))


def max_pulse_width(p: StageProfile) -> float:
    """MAX_WIDTH_TAU mechanical time constants (beyond, viscous friction bends eq. 2's law),
    within the limits; 200 ms without viscous friction."""
    w = MAX_WIDTH_TAU * mechanical_time_s(p)
    return min(max(w, p.limits.min_width), p.limits.max_width)


def p_rate(p: StageProfile, gain: float) -> float:
    """P_RATE_HZ, or faster (up to the sensor's rate) where ``gain`` needs it to stay
    stable: K T^2 / M <= P_GAIN_MARGIN."""
    need = math.sqrt(gain / (P_GAIN_MARGIN * p.mass))
    return min(max(P_RATE_HZ, need), p.sensor.sample_rate)


def max_p_gain(p: StageProfile, rate_Hz: float) -> float:
    return P_GAIN_MARGIN * p.mass * rate_Hz ** 2


def p_damping(p: StageProfile, gain: float) -> float:
    """Velocity damping that makes the P loop critically damped, 2 sqrt(K M) - c (zero where
    the stage's own viscous friction already does it), N s/m."""
    return max(0.0, 2.0 * math.sqrt(gain * p.mass) - p.friction.viscous)


BRAKE_MARGIN = 0.8      # the braking curve's deceleration: this part of the force limit's own
BRAKE_RESPONSE_S = 0.02  # the curve's velocity loop, M / gain: one span of the device's 20 ms
#                          velocity difference (its 10 ms lag costs the loop ~30 deg of phase)
BRAKE_STANDOFF = 0.3     # the curve stops this part of the P threshold before the target


def brake_decel(p: StageProfile, max_force_N: float, coulomb_N: float) -> float:
    """The braking curve's deceleration, m/s^2: BRAKE_MARGIN of what the force limit reversed
    and Coulomb friction give at once, (F_max + F_c) / M; viscous friction, which brakes too, is
    left as margin (paper stage, 1000 N: 1.27e-3 m/s^2; it brakes from 0.88 mm/s in 300 um)."""
    return BRAKE_MARGIN * (max_force_N + coulomb_N) / p.mass


def brake_gain(p: StageProfile) -> float:
    """The braking curve's velocity gain, N s/m: M / BRAKE_RESPONSE_S."""
    return p.mass / BRAKE_RESPONSE_S


def brake_standoff(p_threshold_m: float) -> float:
    """Where the braking curve stops, m before the target: BRAKE_STANDOFF of the P threshold,
    where the first pulse is a short one (paper stage: 0.89 um, a 55 ms pulse)."""
    return BRAKE_STANDOFF * p_threshold_m


def default_b(p: StageProfile, amplitude_N: float) -> float:
    """eq. (2)'s b for a pulse of ``amplitude_N`` from the profile (mass, Coulomb friction)."""
    return closed.b_coefficient(amplitude_N, p.mass, p.friction.coulomb)


IDENTIFY_SPEED_RANGE = 75.0   # speed_max / speed_min of the identification (the paper's 150/2)
IDENTIFY_TRAVEL_FRACTION = 0.19  # the speed steps of one direction cover at most this


def voltage_time_s(p: StageProfile) -> float:
    """M / (c + back-EMF damping): how fast a voltage step's speed settles."""
    from nanopos_cli.config.params import drive_params
    return p.mass / (p.friction.viscous + drive_params(p).emf_damping_Ns_per_m)


def identify_step_time(p: StageProfile) -> float:
    """6.4 voltage-mode time constants (2.5 s on the paper stage), at least 200 samples."""
    return max(6.4 * voltage_time_s(p), 200.0 / p.sensor.sample_rate)


def identify_speed_max(p: StageProfile, step_time_s: float, steps: int) -> float:
    """0.95 F_c / c, where the viscous friction matters as much as the Coulomb friction (150
    um/s on the paper stage), the steps of one direction within 0.19 of the travel."""
    import numpy as np
    travel = p.limits.travel_max - p.limits.travel_min
    unit = float(np.sum(np.geomspace(1.0 / IDENTIFY_SPEED_RANGE, 1.0, steps)))
    by_travel = IDENTIFY_TRAVEL_FRACTION * travel / (unit * step_time_s)
    c = p.friction.viscous
    return min(0.95 * p.friction.coulomb / c, by_travel) if c > 0 else by_travel


def approach_gain(p: StageProfile, amplitude_factor: float = 1.25) -> float:
    """The P gain of a move between experiment positions (at P_RATE_HZ): positioning's."""
    amp = amplitude_factor * p.friction.static
    want = p_gain(p.friction.static, pulse_reach_m(default_b(p, amp), max_pulse_width(p)))
    return min(want, max_p_gain(p, P_RATE_HZ))


def track_gains(p: StageProfile, rate_Hz: float) -> tuple[float, float]:
    """The cascaded P-P loop's gains scaled from the EMPS device's (kp 160.18 /s, kv 8557 N s/m
    on 95.1 kg at 1 kHz): kp = 0.16 rate, kv = 0.09 M rate (the same discrete loop margins)."""
    return 0.16018 * rate_Hz, 0.09 * p.mass * rate_Hz
