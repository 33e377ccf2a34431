"""Which packages and data files the wheel holds, and the simulator compiled into it; everything
else is in pyproject.toml.

Nothing here is listed by hand, so no package can be forgotten:
- code: every package below nanopos_cli/ (find_packages);
- data: experiments/ (example specs, stage profiles, the paper's specs) ships inside the
  wheel as nanopos_cli._experiments, so an installed nanopos runs its examples from any
  directory; every *.yaml below it is included, in whatever folder; data/emps/ (the EMPS
  record and its citation) ships as nanopos_cli._data, so ``--data emps`` reads it anywhere;
- the simulator's compiled kernels: after the build has copied the package, the build runs
  ``nanopos_cli.procedures.kernels`` on that copy, which compiles every kernel into its
  ``_kernels`` folder (numba's cache, for this machine's CPU); the wheel ships the folder, so
  the first command after ``pip install .`` does not compile.  A build that cannot compile
  (no numba in the build environment) says so and builds without: the first command compiles.
tests/test_installed.py checks the installed package.
"""
import os
import subprocess
import sys
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
EXPERIMENTS = HERE / "experiments"
DATA = HERE / "data"


class BuildWithKernels(build_py):
    """build_py, then the kernels compiled into the built package's _kernels folder."""

    def run(self):
        super().run()
        if self.editable_mode or os.environ.get("NANOPOS_BUILD_KERNELS") == "0":
            return
        lib = Path(self.build_lib).resolve()
        kernels = lib / "nanopos_cli" / "_kernels"
        kernels.mkdir(parents=True, exist_ok=True)
        # the built package first, then whatever the build environment puts on the path (pip's
        # isolated build environment brings numpy and numba through PYTHONPATH)
        path = os.pathsep.join(p for p in (str(lib), os.environ.get("PYTHONPATH")) if p)
        env = {**os.environ, "PYTHONPATH": path}
        done = subprocess.run([sys.executable, "-m", "nanopos_cli.procedures.kernels"],
                              cwd=str(lib), env=env, capture_output=True, text=True)
        if done.returncode == 0:
            print(done.stdout.strip())
        else:
            print("nanopos: the simulator's kernels were not compiled in the build (the first "
                  "command compiles them):\n" + done.stderr[-2000:])


setup(
    packages=find_packages(include=["nanopos_cli", "nanopos_cli.*"]) + [
        "nanopos_cli._experiments", "nanopos_cli._data"],
    package_dir={"nanopos_cli._experiments": "experiments", "nanopos_cli._data": "data"},
    package_data={"nanopos_cli._experiments": sorted(
        str(p.relative_to(EXPERIMENTS)) for p in EXPERIMENTS.rglob("*.yaml")),
                  "nanopos_cli._data": sorted(
        str(p.relative_to(DATA)) for p in (DATA / "emps").glob("*") if p.is_file())},
    cmdclass={"build_py": BuildWithKernels},
)
