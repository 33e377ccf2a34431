"""Estimators: friction from current and voltage, inverse dynamics, pre-sliding, pulse sweeps.

Estimators follow the scikit-learn/pysindy convention: ``fit(...)`` returns self and the learned
state ends in an underscore.
"""
