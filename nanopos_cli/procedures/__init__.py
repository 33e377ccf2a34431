"""Experiment procedures, one module per experiment.  Each takes a Stage (or opens one), a sink
for the sample frames (the run journal) and a progress callback, and returns a plain-dict
summary in SI units.  The CLI calls these; so can a notebook."""
