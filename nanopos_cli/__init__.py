"""nanopos: nanometre positioning of friction-limited stages.

The library works without the command line: build a stage with
:func:`nanopos_cli.backends.open_stage`, run procedures from :mod:`nanopos_cli.runner`.
"""

__version__ = "0.1.0"
