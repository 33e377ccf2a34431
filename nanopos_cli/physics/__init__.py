"""Pure models, SI units, no I/O: friction laws, pre-sliding, motor, sensor, the plant."""
