"""Run the installed `nanopos`, by default from a new empty folder, as a user would after
`pip install .`: nothing of the checkout is on its path or in its folder.

``console`` runs the console script pip installed, in a process of its own: the smoke tests
(tests/test_installed.py), and every test that needs a process (its signals, its sys.path, its
environment) use it.  ``nanopos`` runs the same entry point (``nanopos_cli.cli.app:main``, the
console script's target) inside the test's process, from the same installed package
(conftest.py refuses the checkout's copy), with its own argv, working folder, stdout, stderr,
and warnings: a process start costs about a second (numpy, scipy, pandas, the compiled
kernels), which was half of the suite's time.  ``NANOPOS_TEST_PROCESS=1`` runs every
``nanopos`` call through the console script instead.
"""
import contextlib
import io
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import warnings
from pathlib import Path


def console_script(name: str = "nanopos") -> str:
    """The console script pip installed beside this interpreter (venv, system or user site)."""
    exe = name + (".exe" if os.name == "nt" else "")
    dirs = [sysconfig.get_path("scripts"), Path(sys.executable).parent]
    try:
        dirs.append(sysconfig.get_path("scripts", f"{os.name}_user"))
    except KeyError:
        pass
    for d in dirs:
        p = Path(d) / exe
        if p.is_file():
            return str(p)
    found = shutil.which(name)
    if found is None:
        raise RuntimeError(f"the {name!r} console script is not installed")
    return found


NANOPOS = console_script()


_SCHEMAS: dict = {}


def check_json(args, result: subprocess.CompletedProcess) -> None:
    """Every successful ``--json`` output of the suite, validated against the JSON Schema the
    installed package publishes for its command (``nanopos schema COMMAND``)."""
    args = [str(a) for a in args]
    if result.returncode != 0 or "--json" not in args or not result.stdout.strip():
        return
    import json

    import jsonschema
    command = next(a for a in args if a != "--debug")
    if command not in _SCHEMAS:
        from nanopos_cli.results import schema
        _SCHEMAS[command] = schema(command)
    data = json.loads(result.stdout.splitlines()[0] if command == "emulate" else result.stdout)
    jsonschema.validate(data, _SCHEMAS[command])


def console(*args, cwd=None, timeout=900, **kw) -> subprocess.CompletedProcess:
    """The console script ``nanopos ARGS`` in ``cwd`` (default: a new empty temporary
    folder), in a process of its own; a ``--json`` output is checked against its schema."""
    cwd = cwd if cwd is not None else tempfile.mkdtemp(prefix="nanopos-cwd-")
    result = subprocess.run([NANOPOS, *map(str, args)], capture_output=True, text=True,
                            cwd=cwd, timeout=timeout, **kw)
    check_json(args, result)
    return result


def nanopos(*args, cwd=None, timeout=900, **kw) -> subprocess.CompletedProcess:
    """``nanopos ARGS`` in ``cwd`` (default: a new empty temporary folder), in this process
    (``console`` with ``NANOPOS_TEST_PROCESS=1`` or any subprocess option in ``kw``)."""
    if kw or os.environ.get("NANOPOS_TEST_PROCESS") == "1":
        return console(*args, cwd=cwd, timeout=timeout, **kw)
    cwd = cwd if cwd is not None else tempfile.mkdtemp(prefix="nanopos-cwd-")
    argv = ["nanopos", *map(str, args)]
    code = 0
    out, err = io.StringIO(), io.StringIO()
    here, old_argv, old_stdin = os.getcwd(), sys.argv, sys.stdin
    with warnings.catch_warnings(record=True) as caught, \
            contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        # a fresh process's warning filters: shown once per place, the deprecations not
        warnings.resetwarnings()
        warnings.simplefilter("default")
        for kind in (DeprecationWarning, PendingDeprecationWarning, ImportWarning,
                     ResourceWarning):        # each inserted first: these win
            warnings.simplefilter("ignore", kind)
        try:
            os.chdir(cwd)
            sys.argv, sys.stdin = argv, io.StringIO("")
            from nanopos_cli.cli.app import main
            main()
        except SystemExit as exc:            # as the interpreter maps sys.exit's argument
            if exc.code is None or isinstance(exc.code, int):
                code = exc.code or 0
            else:
                err.write(f"{exc.code}\n")
                code = 1
        finally:
            os.chdir(here)
            sys.argv, sys.stdin = old_argv, old_stdin
    for w in caught:
        err.write(warnings.formatwarning(w.message, w.category, w.filename, w.lineno, w.line))
    result = subprocess.CompletedProcess(argv, code, out.getvalue(), err.getvalue())
    check_json(args, result)
    return result
