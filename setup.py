"""Which packages and data files the wheel holds; everything else is in pyproject.toml.

Nothing here is listed by hand, so no package can be forgotten:
- code: every package below nanopos_cli/ (find_packages);
- data: experiments/ (example specs, stage profiles, the paper's specs) ships inside the
  wheel as nanopos_cli._experiments, so an installed nanopos runs its examples from any
  directory; every *.yaml below it is included, in whatever folder.
tests/test_packaging.py checks both against a built wheel.
"""
from pathlib import Path

from setuptools import find_packages, setup

HERE = Path(__file__).resolve().parent
EXPERIMENTS = HERE / "experiments"

setup(
    packages=find_packages(include=["nanopos_cli", "nanopos_cli.*"]) + ["nanopos_cli._experiments"],
    package_dir={"nanopos_cli._experiments": "experiments"},
    package_data={"nanopos_cli._experiments": sorted(
        str(p.relative_to(EXPERIMENTS)) for p in EXPERIMENTS.rglob("*.yaml"))},
)
