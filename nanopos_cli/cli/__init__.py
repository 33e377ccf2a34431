"""The command line: a thin typer layer over the library.  All rich output lives in render.py."""
