"""The one shape of every experiment, after PyMeasure's Procedure and Bluesky's plans.

``plan(spec, profile)`` resolves the spec against the stage profile once, into a frozen plan in
SI units, checked against the limits (what ``--dry-run`` prints); it raises before anything
moves.  ``run(plan, stage, sink=noop, progress=noop, done=None)`` runs that plan on what the
experiment ``opens`` and returns its result:

- ``"stage"``: one stage, opened at ``start_m(plan)`` (the simulator, or a serial device);
- ``"rig"``: the load rig of the static tests;
- ``"stages"``: a :class:`StageSource`, for experiments that open several stages (a sweep's
  start positions are each their own simulated stage, run in parallel).

``sink`` takes each journal frame as it is measured, ``progress`` a ``{"done", "total"}`` dict,
``done`` what an interrupted run already journaled (from ``resume(journal)``).  Per-run state
(an adaptive law, a rest model) comes fresh from the plan, so many runs share one plan.  What
only a simulator knows (its world's true friction) comes from the stage, never from the
profile the experiment plans with."""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Callable, Mapping, Optional

from nanopos_cli.procedures.frames import noop


@dataclass(frozen=True)
class Plan:
    """A spec resolved against a profile: the SI values the run uses (``plan["width_s"]``),
    with the spec and the profile they came from (not printed)."""
    spec: Any = field(metadata={"internal": True})
    profile: Any = field(metadata={"internal": True})
    values: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "values", MappingProxyType(dict(self.values)))

    def __reduce__(self):           # to worker processes (a mapping proxy does not pickle)
        return (type(self), (self.spec, self.profile, dict(self.values)))

    def __getitem__(self, key: str) -> Any:
        return self.values[key]

    def get(self, key: str, default: Any = None) -> Any:
        return self.values.get(key, default)

    def replaced(self, **values) -> "Plan":
        """This plan with some values changed (a plan is never changed in place)."""
        return type(self)(self.spec, self.profile, {**self.values, **values})

    def shown(self) -> dict:
        """What --dry-run prints: the values as plain data (models as their fields, long
        sample arrays such as a reference trajectory left out)."""
        out = {}
        for k, v in self.values.items():
            if hasattr(v, "model_dump"):
                v = v.model_dump(mode="json")
            elif hasattr(v, "ndim") and getattr(v, "size", 0) > 16:
                continue
            out[k] = v
        return out


@dataclass(frozen=True)
class StageSource:
    """Where an experiment's stages come from: a backend ("sim" or a serial address), the
    profile a simulated world is built from, and the seed of the first one."""
    profile: Any
    backend: str = "sim"
    seed: int = 0
    workers: Optional[int] = None     # processes for stages run at once (simulator only)

    def open(self, start_m: float = 0.0, seed_offset: int = 0):
        from nanopos_cli.backends.factory import open_stage
        return open_stage(self.profile, self.backend, self.seed + seed_offset, start_m=start_m)

    @property
    def identity(self) -> dict:
        return {"backend": self.backend, "stage": self.profile.name, "seed": self.seed}


@dataclass(frozen=True)
class Experiment:
    """An experiment: its plan and run functions and what it needs from the command line
    around it (where the stage starts, how much work there is, how to resume)."""
    kind: str
    plan: Callable[[Any, Any], Any]
    run: Callable[..., dict]
    opens: str = "stage"
    start_m: Callable[[Any], float] = lambda plan: 0.0
    work: Optional[Callable[[Any], tuple[str, int]]] = None
    resume: Optional[Callable[[Any], Any]] = None

    def __call__(self, spec, profile, stage, sink=noop, progress=noop, done=None) -> dict:
        """Plan and run in one call (a library user's shortcut)."""
        return self.run(self.plan(spec, profile), stage, sink, progress, done)


@contextmanager
def opened(experiment: Experiment, plan, world, backend: str = "sim", seed: int = 0,
           workers: int | None = None):
    """What ``experiment`` runs on, opened for ``plan``: a stage at its start, the load rig,
    or a source of stages.  ``world`` is the stage profile a simulated world is built from
    (the plan's own profile, unless the truth differs from what the experiment is told)."""
    if experiment.opens == "stages":
        yield StageSource(world, backend, seed, workers)
        return
    if experiment.opens == "rig":
        from nanopos_cli.backends.factory import open_load_rig
        rig = open_load_rig(world, backend, seed)
        try:
            yield rig
        finally:
            rig.close()
        return
    from nanopos_cli.backends.factory import open_stage
    with open_stage(world, backend, seed, start_m=experiment.start_m(plan)) as stage:
        yield stage


def run_on(experiment: Experiment, plan, world=None, backend: str = "sim", seed: int = 0,
           sink=noop, progress=noop, done=None, workers: int | None = None) -> dict:
    """Open what ``experiment`` needs (from ``world``, default the plan's profile) and run
    ``plan`` on it: the whole experiment in one call."""
    with opened(experiment, plan, world if world is not None else plan.profile, backend, seed,
                workers) as target:
        return experiment.run(plan, target, sink, progress, done)
