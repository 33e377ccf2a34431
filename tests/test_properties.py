"""Property tests: any input to the unit parser, the spec and profile loaders and the data
readers either loads or raises the documented error (UnitError, SpecError, DataError), never
anything else."""
import math
import string

import numpy as np
import pandas as pd
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nanopos_cli.config.experiments import SPEC_KINDS
from nanopos_cli.config.loading import load_profile, load_spec, packaged_experiments
from nanopos_cli.errors import DataError, SpecError, UnitError
from nanopos_cli.io import data_files as dfmod
from nanopos_cli.units import DIMENSIONS, parse

SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])
UNITS = ["m", "mm", "um", "nm", "s", "ms", "us", "N", "mN", "kN", "kg", "g", "Hz", "kHz", "V",
         "Ohm", "mH", "N/m", "N/um", "N s/m", "m/s", "mm/s", "um/s", "/s", "/um", "Fs", "furlong",
         "", " ", "e", "%"]
quantities = st.one_of(
    st.text(max_size=30),
    st.builds(lambda x, u, sp: f"{x!r}{' ' if sp else ''}{u}",
              st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(UNITS),
              st.booleans()),
    st.floats(allow_nan=True, allow_infinity=True), st.integers(), st.none(), st.booleans(),
    st.lists(st.integers(), max_size=2))


@SETTINGS
@given(value=quantities, dimension=st.sampled_from(DIMENSIONS))
def test_unit_parser_reads_or_raises_unit_error(value, dimension):
    try:
        out = parse(value, dimension)
    except UnitError:
        return
    assert isinstance(out, float) and math.isfinite(out)


@SETTINGS
@given(value=st.floats(min_value=-1e6, max_value=1e6, allow_nan=False),
       unit=st.sampled_from([("mm", 1e-3), ("um", 1e-6), ("nm", 1e-9), ("m", 1.0)]))
def test_unit_parser_scales_lengths(value, unit):
    name, factor = unit
    assert parse(f"{value!r} {name}", "length") == pytest.approx(value * factor, rel=1e-12,
                                                                  abs=1e-300)


def _fields(kind):
    cls = SPEC_KINDS[kind]
    return sorted(f.alias or n for n, f in cls.model_fields.items()) + ["bogus"]


values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(),
              st.text(string.printable, max_size=12),
              st.builds(lambda x, u: f"{x} {u}", st.integers(-1000, 1000),
                        st.sampled_from(UNITS))),
    lambda inner: st.one_of(st.lists(inner, max_size=3),
                            st.dictionaries(st.text(string.ascii_lowercase, max_size=8), inner,
                                            max_size=3)),
    max_leaves=6)


@SETTINGS
@given(kind=st.sampled_from(sorted(SPEC_KINDS)), data=st.data())
def test_spec_loader_loads_or_raises_spec_error(kind, data, tmp_path):
    doc = data.draw(st.dictionaries(st.sampled_from(_fields(kind)), values, max_size=4))
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump({"kind": kind, **doc}))
    try:
        loaded = load_spec(path, kind)
    except SpecError as exc:
        assert str(path) in str(exc)
        return
    assert loaded.model.kind == kind


@SETTINGS
@given(text=st.text(max_size=200))
def test_spec_loader_on_any_text(text, tmp_path):
    path = tmp_path / "any.yaml"
    path.write_text(text)
    try:
        load_spec(path, "position")
    except SpecError:
        pass


@SETTINGS
@given(data=st.data())
def test_profile_loader_loads_or_raises_spec_error(data, tmp_path):
    base = yaml.safe_load((packaged_experiments() / "stages" / "paper.yaml").read_text())
    section = data.draw(st.sampled_from(sorted(base)))
    if isinstance(base[section], dict):
        key = data.draw(st.sampled_from(sorted(base[section]) + ["bogus"]))
        base[section][key] = data.draw(values)
    else:
        base[section] = data.draw(values)
    path = tmp_path / "stage.yaml"
    path.write_text(yaml.safe_dump(base))
    try:
        load_profile(str(path))
    except SpecError as exc:
        assert str(path) in str(exc)


COLUMNS = ["time_s", "position_m", "force_N", "voltage_V", "current_A", "speed_m_per_s",
           "position_index", "width_s", "displacement_m", "colour", "time", "force_N"]
cells = st.one_of(st.floats(), st.integers(-5, 5), st.sampled_from(["abc", "", "1e3", "nan"]))


def _read_and_check(path):
    df = dfmod.read_table(str(path))
    kind = dfmod.kind_of(df, str(path))
    cols = {"motion": dfmod.MOTION, "positioning": dfmod.MOTION, "steps": dfmod.STEPS,
            "pulses": dfmod.PULSES, "steady": dfmod.STEADY}[kind]
    dfmod.check_numeric(df, cols, str(path))


@SETTINGS
@given(names=st.lists(st.sampled_from(COLUMNS), min_size=1, max_size=5),
       rows=st.integers(0, 30), data=st.data(), suffix=st.sampled_from([".csv", ".parquet"]))
def test_data_readers_load_or_raise_data_error(names, rows, data, suffix, tmp_path):
    path = tmp_path / f"log{suffix}"
    table = [[data.draw(cells) for _ in names] for _ in range(rows)]
    if suffix == ".csv":
        head = ",".join(names)
        path.write_text(head + "\n" + "".join(",".join(map(str, r)) + "\n" for r in table))
    elif len(set(names)) == len(names):
        df = pd.DataFrame(table, columns=names)
        try:
            df = df.astype(float)
        except (ValueError, TypeError):
            df = df.astype(str)
        df.to_parquet(path)
    else:
        path.write_bytes(b"PAR1 not really parquet")
    try:
        _read_and_check(path)
    except DataError as exc:
        assert path.name in str(exc) or "not a log" in str(exc) or "column" in str(exc)


@SETTINGS
@given(blob=st.binary(max_size=400), suffix=st.sampled_from([".csv", ".parquet", ".txt"]))
def test_data_readers_on_any_bytes(blob, suffix, tmp_path):
    path = tmp_path / f"blob{suffix}"
    path.write_bytes(blob)
    try:
        _read_and_check(path)
    except DataError:
        pass


def test_a_valid_motion_log_reads(tmp_path):
    t = np.arange(50) * 1e-3
    path = tmp_path / "ok.csv"
    pd.DataFrame({"time_s": t, "position_m": t * 0.01, "force_N": t * 0 + 1.0}).to_csv(
        path, index=False)
    _read_and_check(path)
