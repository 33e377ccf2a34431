"""What every command's options share: help texts, option aliases, and turning option strings
into a validated spec (units parsed once, here at the boundary)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Optional

import typer

from nanopos_cli.errors import SpecError, UnitError
from nanopos_cli.units import parse

if TYPE_CHECKING:                      # the models load when a command runs, not for --help
    from nanopos_cli.config.loading import Loaded
    from nanopos_cli.config.profile import StageProfile

SPEC_HELP = "Experiment spec (YAML). Default: the shipped example for this command."
STAGE_HELP = ("Stage profile: a shipped name (paper, paper-macro, paper-slide, paper-ripple, "
              "paper-map, emps-like, nano-slide) or a path to a YAML file (./my-stage.yaml).")
JSON_HELP = "Print the summary as JSON on stdout (human output goes to stderr)."
OUT_HELP = "Directory under which the run directory is written (default: the spec's, data/runs)."

Spec = Annotated[Optional[Path], typer.Option("--spec", help=SPEC_HELP)]
Stage = Annotated[Optional[str], typer.Option("--stage", help=STAGE_HELP)]
Seed = Annotated[Optional[int], typer.Option("--seed", help="Random seed of the simulator.")]
Backend = Annotated[Optional[str], typer.Option(
    "--backend", help="sim (default), or the stage's serial address: /dev/ttyUSB0, "
                      "socket://127.0.0.1:PORT, or what `nanopos emulate` prints.")]
Out = Annotated[Optional[str], typer.Option("--out", help=OUT_HELP)]
Json = Annotated[bool, typer.Option("--json", help=JSON_HELP)]
DryRun = Annotated[bool, typer.Option("--dry-run", help="Print the plan (checked against the "
                                     "limits) and exit; nothing moves, nothing is written.")]
Resume = Annotated[Optional[Path], typer.Option(
    "--resume", help="Go on with an interrupted run in this run directory, with the spec and "
                     "stage profile of its record (refused when they changed).")]
Workers = Annotated[Optional[int], typer.Option("--workers",
                                                help="Processes (default: all cores).")]


def plot_option(what: str):
    return Annotated[Optional[bool], typer.Option("--plot/--no-plot", help=f"Write {what}.")]


def quantity(value: str | None, dimension: str, option: str) -> float | None:
    """An option's quantity in SI ("10um" -> 1e-05), or None when not given."""
    if value is None:
        return None
    try:
        return parse(value, dimension)
    except UnitError as exc:
        raise SpecError(str(exc), field=option) from None


def quantities(text: str | None, dimension: str, option: str) -> list[float] | None:
    """A comma-separated list of quantities in SI ("5ms,10ms" -> [0.005, 0.01]), or None."""
    if text is None:
        return None
    return [quantity(v.strip(), dimension, option) for v in text.split(",") if v.strip()]


def at_least(value: int | None, minimum: int, option: str) -> int | None:
    if value is not None and value < minimum:
        raise SpecError(f"must be at least {minimum}", field=option)
    return value


@dataclass
class Prepared:
    """A command's spec with its options applied, and the stage profile it runs on."""
    loaded: Loaded
    spec: Any
    profile: StageProfile
    provenance: dict
    from_file: bool

    @property
    def spec_text(self) -> str | None:
        return self.loaded.text if self.from_file else None

    def resolved(self, **extra) -> dict:
        return {"spec": self.spec.model_dump(mode="json", by_alias=True),
                "stage_profile": self.profile.model_dump(mode="json", by_alias=True),
                "provenance": self.provenance, **extra}


def prepare(kind: str, spec_path: Path | None, stage: str | None, seed: int | None,
            backend: str | None, out: str | None, plot: bool | None = None,
            **options: tuple[Any, str]) -> Prepared:
    """Load the spec of ``kind`` (the shipped example without ``--spec``), apply the common
    options and ``options`` (field -> (value, option name); None values are not given), and
    validate the result as a whole."""
    from pydantic import ValidationError

    from nanopos_cli.config.loading import load_spec, stage_of
    loaded = load_spec(spec_path, kind)
    spec = loaded.model
    data = spec.model_dump(by_alias=True)
    given = {"seed": (seed, "--seed"), "backend": (backend, "--backend"), **options}
    if stage is not None:
        given["stage"] = (stage, "--stage")
    for field, (value, _opt) in given.items():
        if value is not None:
            data[field] = value
    output = dict(data["output"])
    for field, value in (("dir", out), ("plot", plot)):
        if value is not None:
            output[field] = value
    data["output"] = output
    try:
        spec = type(spec).model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        top = str(err["loc"][0]) if err["loc"] else ""
        opt = given.get(top, (None, f"--{top.replace('_', '-')}"))[1]
        raise SpecError(err["msg"].removeprefix("Value error, "), field=opt) from None
    profile, prov = stage_of(spec)
    from nanopos_cli.io.records import check_output_dir
    check_output_dir(spec.output.dir)
    return Prepared(loaded, spec, profile, prov, spec_path is not None)


def prepare_resume(kind: str, run_dir: Path, spec_path: Path | None = None,
                   stage: str | None = None) -> Prepared:
    """The spec and stage of an interrupted run's record, checked: it is a ``kind`` run, not
    complete, and neither a --spec/--stage given nor the profile file on disk has changed."""
    import hashlib
    import json

    from nanopos_cli.config.loading import SPEC_KINDS, Loaded, load_profile
    d = Path(run_dir)
    try:
        meta = json.loads((d / "metadata.json").read_text(encoding="utf-8"))
        resolved = json.loads((d / "spec.resolved.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise SpecError(f"{d}: not a run directory (no readable metadata.json and "
                        f"spec.resolved.json)", field="--resume") from None
    if meta.get("command") != kind:
        raise SpecError(f"{d} is a {meta.get('command')!r} run, not {kind!r}",
                        field="--resume")
    if meta.get("status") == "ok":
        raise SpecError(f"{d}: the run is complete; nothing to resume", field="--resume")
    prov = resolved.get("provenance", {})
    if spec_path is not None:
        text = Path(spec_path).read_text(encoding="utf-8")
        if hashlib.sha256(text.encode()).hexdigest() != meta.get("spec_sha256"):
            raise SpecError(f"{spec_path} is not the spec of {d} (it changed): resume runs the "
                            f"recorded spec; start a new run for a new one", field="--spec")
    if stage is not None and load_profile(stage).sha256 != prov.get("stage_sha256"):
        raise SpecError(f"stage {stage!r} is not the profile of {d}", field="--stage")
    stage_file = prov.get("stage_file")
    if stage_file and Path(stage_file).is_file() and \
            load_profile(str(Path(stage_file).resolve())).sha256 != prov.get("stage_sha256"):
        raise SpecError(f"{stage_file} changed since the run in {d}: resume needs the same "
                        f"stage profile", field="--resume")
    data = dict(resolved["spec"])
    data["stage"] = resolved["stage_profile"]          # the profile as recorded, inline
    spec = SPEC_KINDS[kind].model_validate(data)
    text = (d / "spec.yaml").read_text(encoding="utf-8") if (d / "spec.yaml").exists() else ""
    loaded = Loaded(spec, text, str(d / "spec.yaml"), meta.get("spec_sha256", ""))
    return Prepared(loaded, spec, spec.stage, prov, (d / "spec.yaml").exists())
