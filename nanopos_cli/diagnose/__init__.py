"""Diagnosis (issue 6): residuals of a declared model, candidate effects, selection.

STATUS: incomplete, not wired into the CLI, no tests yet; issue 6 stays open.

What works (measured on simulated EMPS-like records, trajectory.record_motion, seed 0):
position-periodic friction found with amplitude 0.147 (truth 0.1455) and period 6.861 mm
(6.856); cogging 1.073 N (1.066) at 8.326 mm (8.319); a preload spring 68.49 N/m (68.53).
On the real EMPS record: direction asymmetry, a low-speed term and a weak spring
(rms 1.97 -> 1.23 N), with remaining structure reported.

Known failure, to fix before wiring it in: with the force and the non-linear columns filtered
(parallel filtering), the samples within the filter's support around each stop/start are not
described by sign(v) friction; a "cogging" at the shortest admissible period (~1.3 mm, about
10 samples at top speed) and a Stribeck term at ~0.7 mm/s then fit those transients in every
record, also with no effect present.  Candidate cures: a stick-slip-aware friction regressor,
or excluding a guard window of about 2 / cutoff around standstill (costs acceleration data,
hence the mass); and a lower bound on Stribeck velocities above the stuck threshold.
"""
