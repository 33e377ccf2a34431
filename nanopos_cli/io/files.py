"""Files and folders of runs: atomic writes, and run folders that no two runs share."""

from __future__ import annotations

import os
from pathlib import Path

from nanopos_cli.errors import NanoposError


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` whole or not at all (a temporary file, then a rename)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")   # one per writing process
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def unique_dir(base: str | Path, name: str) -> Path:
    """A new directory ``base/name`` that no other run has (``name-2``, ``name-3``, ... when
    another run made that name first: two runs never share a folder)."""
    base = Path(base)
    try:
        base.mkdir(parents=True, exist_ok=True)
        for k in range(1, 1000):
            path = base / (name if k == 1 else f"{name}-{k}")
            try:
                path.mkdir()
                return path
            except FileExistsError:
                continue
    except OSError as exc:
        raise NanoposError(f"{base}: cannot create the run directory: {exc}") from exc
    raise NanoposError(f"{base}: cannot create the run directory: {name} is taken")


def check_output_dir(out_dir: str | Path) -> None:
    """Refuse, before anything moves, an output directory that could not be created."""
    base = Path(out_dir)
    p = base
    while not p.exists() and p != p.parent:
        p = p.parent
    if not p.is_dir():
        raise NanoposError(f"{base}: cannot create the run directory: {p} is not a directory")
    if not os.access(p, os.W_OK | os.X_OK):
        raise NanoposError(f"{base}: cannot create the run directory: {p} is not writable")
