"""nanopos: nanometre positioning of friction-limited stages.

The library works without the command line: open a stage with
:func:`nanopos_cli.backends.factory.open_stage`, plan and run an experiment with the
procedures of :mod:`nanopos_cli.procedures` (for example ``procedures.position.plan_position``
and ``run_position``).
"""

__version__ = "0.1.0"
