"""Reading specs and profiles from YAML: every problem becomes one SpecError naming file, line and
field.  A bare stage name is a shipped profile; anything else is a path."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from nanopos_cli.config.campaign import CampaignSpec
from nanopos_cli.config.experiments import SPEC_KINDS as EXPERIMENT_KINDS

SPEC_KINDS = {**EXPERIMENT_KINDS, "campaign": CampaignSpec}
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.errors import SpecError


@dataclass(frozen=True)
class Loaded:
    model: Any
    text: str
    path: str
    sha256: str


def _line_of(node, loc: tuple) -> int | None:
    """1-based line of the YAML node at pydantic location ``loc`` (best effort)."""
    line = node.start_mark.line + 1 if node is not None else None
    for key in loc:
        if isinstance(node, yaml.MappingNode):
            nxt = None
            for k, v in node.value:
                if k.value == key or (key == "lambda_" and k.value == "lambda"):
                    nxt, line = v, k.start_mark.line + 1
                    break
            if nxt is None:
                return line
            node = nxt
        elif isinstance(node, yaml.SequenceNode) and isinstance(key, int):
            if key < len(node.value):
                node = node.value[key]
                line = node.start_mark.line + 1
            else:
                return line
        else:
            return line
    return line


# libyaml's safe loader where PyYAML was built with it (the same documents, ten times faster)
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _parse_yaml(text: str, path: str):
    try:
        node = yaml.compose(text, Loader=_LOADER)
        data = yaml.load(text, Loader=_LOADER)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise SpecError(f"malformed YAML: {problem}", file=path, line=line) from exc
    if data is None:
        # an empty file is refused everywhere (validate, --spec, --stage): more often a file
        # cut short than a wish for the defaults, which running without it gives
        raise SpecError("empty file: nothing in it (a spec needs at least its kind, e.g. "
                        "'kind: position'; leave out --spec to run the shipped defaults)",
                        file=path, line=1)
    if not isinstance(data, dict):
        raise SpecError("expected a mapping at the top level", file=path, line=1)
    return node, data


def _validate(model_cls, data: dict, node, path: str, prefix: tuple = ()):
    try:
        return model_cls.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(x for x in err["loc"] if not (isinstance(x, str) and x in (
            "str", "StageProfile", "float", "function-before[conv(), float]")))
        loc = tuple(x for x in loc if not str(x).startswith("function-"))
        field = ".".join(str(x) for x in prefix + loc) or None
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        more = len(exc.errors()) - 1
        if more:
            msg += f" (and {more} more problem{'s' if more > 1 else ''})"
        raise SpecError(msg, file=path, line=_line_of(node, loc), field=field) from None


def shipped_spec(path: str | Path) -> Path:
    """``path`` when it exists; else the shipped example it names, from any folder: a bare
    name (``campaign-scatter-noise``), or a path of the checkout's experiments/ folder
    (``experiments/paper/fig11-10um.yaml``); else ``path`` (its reading says what is missing)."""
    p = Path(path)
    if p.exists():
        return p
    shipped = packaged_experiments()
    parts = p.parts[1:] if p.parts[:1] == ("experiments",) else p.parts
    for cand in (shipped.joinpath(*parts), shipped.joinpath(*parts).with_suffix(".yaml")):
        if parts and cand.is_file():
            return cand
    return p


def _read(path: str | Path) -> str:
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        examples = sorted(f.stem for f in packaged_experiments().glob("*.yaml"))
        raise SpecError(f"no such file (the shipped examples, by name from any folder: "
                        f"{', '.join(examples)}; they are in {packaged_experiments()})",
                        file=str(path)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"cannot read: {exc}", file=str(path)) from exc


def shipped_folder(package: str, checkout: str) -> Path:
    """A folder the wheel ships as ``package`` (``nanopos_cli._experiments``, ``_data``): the
    installed one, or the checkout's ``checkout`` folder in a bare checkout never installed."""
    try:
        return Path(str(resources.files(package)))
    except ModuleNotFoundError:
        return Path(__file__).resolve().parent.parent.parent / checkout


def packaged_experiments() -> Path:
    """The shipped example specs and stage profiles: the installed package's
    ``nanopos_cli._experiments`` (the checkout's experiments/, which the wheel ships)."""
    return shipped_folder("nanopos_cli._experiments", "experiments")


def stage_names() -> list[str]:
    return sorted(p.stem for p in (packaged_experiments() / "stages").glob("*.yaml"))


def is_profile_name(ref: str) -> bool:
    """A bare name (no folder, no .yaml/.yml ending) names a shipped profile; else a path."""
    return "/" not in ref and "\\" not in ref and Path(ref).suffix not in (".yaml", ".yml")


def resolve_profile_path(ref: str, base_dir: str | Path | None = None) -> Path:
    """The file a stage reference means.  A bare name is always the shipped profile, whatever
    the working directory holds (a file of one's own is given by its path, ``./paper.yaml``);
    a relative path is relative to ``base_dir`` when given (the folder of the spec that names
    it), else to the working directory."""
    if is_profile_name(ref):
        cand = packaged_experiments() / "stages" / f"{ref}.yaml"
        if cand.is_file():
            return cand
        raise SpecError(f"no shipped stage profile named {ref!r} (shipped: "
                        f"{', '.join(stage_names())}); give a file of your own by its path, "
                        f"e.g. ./{ref}.yaml", field="stage")
    p = Path(ref).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = Path(base_dir) / p
    return p


def load_profile(name_or_path: str, base_dir: str | Path | None = None) -> Loaded:
    path = resolve_profile_path(name_or_path, base_dir)
    text = _read(path)
    node, data = _parse_yaml(text, str(path))
    model = _validate(StageProfile, data, node, str(path))
    _check_profile(model, str(path), node)
    return Loaded(model, text, str(path), hashlib.sha256(text.encode()).hexdigest())


def draft_names() -> list[str]:
    return sorted(p.stem for p in (packaged_experiments() / "drafts").glob("*.yaml"))


def load_draft(ref: str) -> Loaded:
    """A draft profile (``nanopos commission --draft``): a shipped draft's name
    (experiments/drafts/) or a path; friction may be missing."""
    from nanopos_cli.config.profile import DraftProfile
    if is_profile_name(ref):
        path = packaged_experiments() / "drafts" / f"{ref}.yaml"
        if not path.is_file():
            raise SpecError(f"no shipped draft named {ref!r} (shipped: "
                            f"{', '.join(draft_names())}); give a file of your own by its path",
                            field="--draft")
    else:
        path = Path(ref).expanduser()
    text = _read(path)
    node, data = _parse_yaml(text, str(path))
    model = _validate(DraftProfile, data, node, str(path))
    if model.limits.travel_min >= model.limits.travel_max:
        raise SpecError("travel_min must be below travel_max", file=str(path),
                        line=_line_of(node, ("limits", "travel_min")), field="limits.travel_min")
    return Loaded(model, text, str(path), hashlib.sha256(text.encode()).hexdigest())


def _check_profile(m: StageProfile, path: str, node) -> None:
    if m.friction.coulomb > m.friction.static:
        raise SpecError("coulomb friction exceeds static friction", file=path,
                        line=_line_of(node, ("friction", "coulomb")), field="friction.coulomb")
    if m.limits.travel_min >= m.limits.travel_max:
        raise SpecError("travel_min must be below travel_max", file=path,
                        line=_line_of(node, ("limits", "travel_min")), field="limits.travel_min")


def load_spec(path: str | Path | None, kind: str) -> Loaded:
    """Read and validate an experiment spec of ``kind``; None means the shipped example."""
    path = packaged_experiments() / f"{kind}.yaml" if path is None else shipped_spec(path)
    text = _read(path)
    node, data = _parse_yaml(text, str(path))
    got = data.get("kind", kind)
    if got != kind:
        raise SpecError(f"this is a {got!r} spec, not {kind!r}", file=str(path),
                        line=_line_of(node, ("kind",)), field="kind")
    model = _validate(SPEC_KINDS[kind], data, node, str(path))
    if isinstance(model.stage, StageProfile):
        _check_profile(model.stage, str(path), None)
    # a profile path in a spec is relative to the spec's folder, not to where one runs it
    for key in ("stage", "model"):
        ref = getattr(model, key, None)
        if (isinstance(ref, str) and not is_profile_name(ref)
                and not Path(ref).expanduser().is_absolute()):
            model = model.model_copy(update={key: str(Path(path).parent / ref)})
    return Loaded(model, text, str(path), hashlib.sha256(text.encode()).hexdigest())


def validate_file(path: str | Path) -> Loaded:
    """Validate a spec of whatever kind it declares, or a stage profile (no ``kind``)."""
    path = shipped_spec(path)
    text = _read(path)
    node, data = _parse_yaml(text, str(path))
    kind = data.get("kind")
    if kind is None:
        if "mass" in data and "friction" in data:
            return load_profile(str(path))
        if "mass" in data and "limits" in data:       # a draft for nanopos commission
            return load_draft(str(path))
        raise SpecError("no 'kind' key: say which experiment this spec is for "
                        f"({', '.join(SPEC_KINDS)})", file=str(path), line=1, field="kind")
    if kind not in SPEC_KINDS:
        raise SpecError(f"unknown kind {kind!r} (known: {', '.join(SPEC_KINDS)})",
                        file=str(path), line=_line_of(node, ("kind",)), field="kind")
    return load_spec(path, kind)


def stage_of(spec, override: str | None = None) -> tuple[StageProfile, dict]:
    """The stage profile a spec uses (or ``override``), with its provenance."""
    ref = override if override is not None else spec.stage
    if isinstance(ref, StageProfile):
        return ref, {"stage": "inline"}
    loaded = load_profile(ref)
    return loaded.model, {"stage": ref, "stage_file": loaded.path, "stage_sha256": loaded.sha256,
                          "stage_source": "shipped" if is_profile_name(ref) else "file"}


def force_value(value: float | str, profile: StageProfile, field: str = "amplitude",
                static_N: float | None = None) -> float:
    """A force given in SI, with a unit, or relative to the profile ("1.25 Fs", "0.6 limit";
    Fs is ``static_N`` where the model knows the local value)."""
    from nanopos_cli.config.relative import resolved
    return resolved(value, "force", profile, field,
                    local={"Fs": static_N} if static_N is not None else None)
