"""Run the installed `nanopos` console script, by default from a new empty folder, as a user
would after `pip install .`: nothing of the checkout is on its path or in its folder."""
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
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


def nanopos(*args, cwd=None, timeout=900, **kw) -> subprocess.CompletedProcess:
    """``nanopos ARGS`` in ``cwd`` (default: a new empty temporary folder)."""
    cwd = cwd if cwd is not None else tempfile.mkdtemp(prefix="nanopos-cwd-")
    return subprocess.run([NANOPOS, *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout, **kw)
