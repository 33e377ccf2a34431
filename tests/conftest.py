"""Tests run against the nanopos that pip installed, never the checkout's copy.

`python -m pytest` from the checkout puts the checkout first on sys.path, where its
nanopos_cli/ would shadow the installed package (and hide a wheel that lacks a subpackage).
So the checkout is taken off sys.path before anything imports nanopos_cli, and the session
refuses to start when nanopos_cli still comes from the checkout, unless the install is
editable (then the checkout *is* what is installed). Command-line tests run the installed
`nanopos` console script from an empty folder (clirun.py).
"""
import json
import os
import sys
from importlib import metadata
from pathlib import Path

# One BLAS thread per test process, set before numpy loads OpenBLAS: pytest-xdist runs a worker
# per core, and each worker's OpenBLAS threads (one per core) would spin against the other's
# (the diagnosis tests: 95 s instead of 53 s on 2 cores).  The console scripts the tests start
# inherit it.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import pytest  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path[:] = [p for p in sys.path if Path(p or os.curdir).resolve() != ROOT]


def _editable_install() -> bool:
    try:
        text = metadata.distribution("nanopos").read_text("direct_url.json") or "{}"
    except metadata.PackageNotFoundError:
        return False
    return bool(json.loads(text).get("dir_info", {}).get("editable"))


def pytest_configure(config):
    try:
        import nanopos_cli
    except ModuleNotFoundError:
        raise pytest.UsageError("nanopos is not installed: run  python -m pip install '.[test]'"
                                "  first (the tests test the installed package)") from None
    where = Path(nanopos_cli.__file__).resolve().parent
    if where.is_relative_to(ROOT) and not _editable_install():
        raise pytest.UsageError(f"nanopos_cli was imported from the checkout ({where}), not from "
                                f"the installed package; run the tests as the README says")


@pytest.fixture(scope="session")
def paper():
    from nanopos_cli.config.loading import load_profile
    return load_profile("paper").model


@pytest.fixture(scope="session")
def paper_macro():
    from nanopos_cli.config.loading import load_profile
    return load_profile("paper-macro").model
