"""Diagnosis: residuals of a declared model on measured data, candidate effects it lacks, and
their selection by held-out error.

``core.Diagnosis`` (motion logs) and ``tables`` (friction points, pulse records) are the
estimators behind ``nanopos diagnose``; ``effects`` holds the candidate library; ``selection``
the shared least squares, cross-validation and forward selection; ``rest`` and ``reversal`` the
reading at rest and the starts of motion.
"""
