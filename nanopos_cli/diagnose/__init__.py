"""Diagnosis (issue 6): residuals of a declared model, candidate effects, selection.

``core.Diagnosis`` is the estimator behind ``nanopos diagnose``; ``effects`` holds the
candidate library.  Not done yet: the simulator's Stribeck rise, backlash and reading drift are
not detected on the EMPS-like excitation, and the control loop (positioning with the augmented
model) is not closed; see the README's Diagnosis section.
"""
