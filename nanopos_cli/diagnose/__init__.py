"""Diagnosis (issue 6): residuals of a declared model, candidate effects, selection.

STATUS: incomplete, not wired into the CLI.  What works: the candidate library (position-
periodic friction, cogging, spring, direction asymmetry, Stribeck, quadratic drag, time drift),
forward selection by blocked cross-validation with a BIC check, residual-structure tests,
validation on a second record.  On the EMPS record it selects direction asymmetry, a low-speed
term and a weak spring (rms 1.97 -> 1.23 N) and reports remaining structure.  Known failure: on
simulated EMPS-like records (trajectory.record_motion) the low-speed candidate picks up an
artifact at the stuck/sliding boundary even with no effect present, and position-periodic
friction of 15 % went undetected in one case; the friction regressor near standstill needs a
better model before the issue's tests can pass.
"""
