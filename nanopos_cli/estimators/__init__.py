"""Estimators (fit() returns self, learned state ends in an underscore): steady-state friction
from current and voltage, inverse dynamics of motion logs, pre-sliding load tests, pulse sweeps."""
