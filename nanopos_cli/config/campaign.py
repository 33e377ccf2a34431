"""Campaign specs: a base experiment studied over a grid or a random design of conditions.

A factor is a dotted path into the base experiment's spec (``spec.adaptive.forgetting``) or
into the stage profile (``stage.scatter.macro``, ``stage.sensor.noise_rms``,
``stage.undeclared.position_periodic.amplitude``), with its values (a grid) or a range (a
random design, uniform or log-uniform, seeded).  Values are given as in the spec or the
profile (with units); each design point is validated as a whole spec and a whole profile, so a
bad value is refused, naming the factor, before anything runs.
"""

from __future__ import annotations

import copy
import itertools
from typing import Any, Literal, Union

import numpy as np
from pydantic import Field, model_validator

from nanopos_cli.config.experiments import SPEC_KINDS, OutputSpec
from nanopos_cli.config.profile import StageProfile
from nanopos_cli.config.quantities import Closed
from nanopos_cli.errors import SpecError

BASES = ("position", "pulse", "sweep", "identify")


class RangeSpec(Closed):
    from_: Union[float, str] = Field(alias="from")
    to: Union[float, str]
    log: bool = False


class DesignSpec(Closed):
    kind: Literal["grid", "random"] = "grid"
    factors: dict[str, Union[list[Any], RangeSpec]]
    samples: int = Field(default=10, ge=1, le=100000)      # random designs
    seed: int = 0

    @model_validator(mode="after")
    def _shape(self):
        if not self.factors:
            raise ValueError("a design needs at least one factor")
        for path, v in self.factors.items():
            if not (path.startswith("spec.") or path.startswith("stage.")):
                raise ValueError(f"factor {path!r}: a path starts with 'spec.' or 'stage.'")
            if self.kind == "grid" and not isinstance(v, list):
                raise ValueError(f"factor {path!r}: a grid takes a list of values")
            if isinstance(v, list) and not v:
                raise ValueError(f"factor {path!r}: no values")
        return self


class CampaignSpec(Closed):
    kind: Literal["campaign"] = "campaign"
    base: Literal["position", "pulse", "sweep", "identify"] = "position"
    spec: dict[str, Any] = {}                 # the base experiment's spec (its keys, inline)
    stage: Union[str, StageProfile] = "paper"
    design: DesignSpec
    seeds: int = Field(default=10, ge=1, le=100000)      # runs per design point
    seed: int = 0                                        # the first seed of every point
    chunk: int | None = Field(default=None, ge=1)        # runs per task (default: balanced)
    output: OutputSpec = OutputSpec()


def _split(v, path: str) -> tuple[float, str]:
    """A range end: a number, or "number unit" (the unit is kept for the generated values)."""
    if isinstance(v, (int, float)):
        return float(v), ""
    num, _, unit = str(v).strip().partition(" ")
    try:
        return float(num), unit.strip()
    except ValueError:
        raise SpecError(f"range end {v!r} is not 'number unit'", field=f"design.{path}") from None


def design_points(design: DesignSpec) -> list[dict[str, Any]]:
    """The design's points: factor path -> value (as written, units kept)."""
    paths = list(design.factors)
    if design.kind == "grid":
        return [dict(zip(paths, combo)) for combo in
                itertools.product(*(design.factors[p] for p in paths))]
    rng = np.random.default_rng([design.seed, 0xCA4])
    points = []
    for _ in range(design.samples):
        pt = {}
        for p in paths:
            f = design.factors[p]
            if isinstance(f, list):
                pt[p] = f[int(rng.integers(len(f)))]
                continue
            (lo, unit), (hi, _) = _split(f.from_, p), _split(f.to, p)
            u = rng.uniform()
            v = float(np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo)))) if f.log else \
                float(lo + u * (hi - lo))
            pt[p] = f"{v!r} {unit}" if unit else v
        points.append(pt)
    return points


def _set(doc: dict, dotted: list[str], value, path: str) -> None:
    node = doc
    for key in dotted[:-1]:
        if node.get(key) is None:
            node[key] = {}
        if not isinstance(node[key], dict):
            raise SpecError(f"{path!r} does not lead to a field", field=f"design.{path}")
        node = node[key]
    node[dotted[-1]] = value


def point_models(campaign: CampaignSpec, profile: StageProfile, point: dict[str, Any]):
    """The base spec and the stage profile of one design point, validated."""
    spec_doc = copy.deepcopy(campaign.spec)
    stage_doc = profile.model_dump(mode="json", by_alias=True, exclude_none=True)
    for path, value in point.items():
        head, *rest = path.split(".")
        if not rest:
            raise SpecError("a path names a field below spec. or stage.", field=f"design.{path}")
        _set(spec_doc if head == "spec" else stage_doc, rest, value, path)
    try:
        prof = StageProfile.model_validate(stage_doc)
    except ValueError as exc:
        raise SpecError(_first(exc), field="design (stage)") from None
    spec_doc["stage"] = prof.model_dump(mode="json", by_alias=True)
    spec_doc.setdefault("kind", campaign.base)
    try:
        spec = SPEC_KINDS[campaign.base].model_validate(spec_doc)
    except ValueError as exc:
        raise SpecError(_first(exc), field="design (spec)") from None
    return spec, prof


def _first(exc: Exception) -> str:
    errors = getattr(exc, "errors", None)
    if callable(errors):
        e = errors()[0]
        return f"{'.'.join(map(str, e['loc']))}: {e['msg']}"
    return str(exc).splitlines()[0]
