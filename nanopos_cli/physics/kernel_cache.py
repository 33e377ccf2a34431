"""Where nanopos keeps its compiled kernels, and the digest that stamps them (no numba here:
the command line asks whether the simulator is compiled without importing it).

The kernels are compiled when the package is built (setup.py runs backends/sim_compile.py into
the package's own ``_kernels`` folder, which the wheel ships): an installed nanopos starts
compiled on the machine that built it.  Where that folder is missing or cannot be written
(another machine's build, a read-only install, an editable checkout), the kernels of this
version are kept under $NUMBA_CACHE_DIR, else $XDG_CACHE_HOME or ~/.cache, then
``nanopos/numba-VERSION``.  Each kernel's cache is stamped with a digest of its module and of
every nanopos module it imports, transitively, read from the sources (physics/jit.py).
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
from pathlib import Path

from nanopos_cli import __version__

PACKAGE_ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "nanopos_cli"


def shipped_root() -> Path:
    """The package's own kernel folder (filled when the package is built)."""
    return PACKAGE_ROOT / "_kernels"


def _writable(path: Path) -> bool:
    return path.is_dir() and os.access(path, os.W_OK)


def cache_root() -> Path:
    """Where the compiled kernels of this version are kept: the package's own folder where it
    exists and can be written, else the user's cache."""
    if _writable(shipped_root()):
        return shipped_root()
    return user_root()


def user_root() -> Path:
    """The user's kernel cache for this version."""
    base = os.environ.get("NUMBA_CACHE_DIR") or os.environ.get("XDG_CACHE_HOME") or \
        str(Path.home() / ".cache")
    return Path(base) / "nanopos" / f"numba-{__version__}"


def _module_file(name: str) -> Path | None:
    parts = name.split(".")[1:]
    if not parts:
        return PACKAGE_ROOT / "__init__.py"
    rel = Path(*parts)
    for p in (PACKAGE_ROOT / rel.with_suffix(".py"), PACKAGE_ROOT / rel / "__init__.py"):
        if p.is_file():
            return p
    return None


_IMPORT = re.compile(r"^[ \t]*(?:from[ \t]+(nanopos_cli[\w.]*)[ \t]+import[ \t]+"
                     r"(?:\(([^)]*)\)|([^\n]*))|import[ \t]+(nanopos_cli[\w.]*))", re.MULTILINE)


def _imports(path: Path) -> set[str]:
    """The nanopos modules a source file imports (at any indentation: a function's own
    imports count too)."""
    found = set()
    for m in _IMPORT.finditer(path.read_text(encoding="utf-8")):
        if m.group(4):
            found.add(m.group(4))
            continue
        found.add(m.group(1))
        names = m.group(2) if m.group(2) is not None else m.group(3).split("#")[0]
        found |= {f"{m.group(1)}.{n.split()[0]}" for n in names.split(",") if n.split()}
    return {m for m in found if _module_file(m) is not None}


@functools.lru_cache(maxsize=None)
def source_digest(module: str) -> str:
    """A digest of ``module``'s source and of every nanopos module it imports, transitively."""
    seen, todo = set(), [module]
    while todo:
        m = todo.pop()
        if m in seen or _module_file(m) is None:
            continue
        seen.add(m)
        todo += sorted(_imports(_module_file(m)))
    digest = hashlib.sha256(__version__.encode())
    for m in sorted(seen):
        digest.update(m.encode() + b"\0" + _module_file(m).read_bytes())
    return digest.hexdigest()[:20]


def marker(module: str) -> Path:
    """A file that says ``module``'s kernels were all compiled into the cache (its digest in
    the name: a changed source has no marker)."""
    return cache_root() / f"compiled-{module.rsplit('.', 1)[-1]}-{source_digest(module)}"


def is_compiled(module: str) -> bool:
    return marker(module).exists()


def mark_compiled(module: str) -> None:
    """Leave ``marker(module)``, where the cache folder can be written."""
    try:
        path = marker(module)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.touch()
    except OSError:
        pass
