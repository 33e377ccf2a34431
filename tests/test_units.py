import pytest

from nanopos_cli.errors import UnitError
from nanopos_cli.units import format_si, parse


@pytest.mark.parametrize("text,dim,value", [
    ("10um", "length", 1e-5), ("10 µm", "length", 1e-5), ("1mm", "length", 1e-3),
    ("200 ms", "time", 0.2), ("342.5 N", "force", 342.5), ("1.25 kN", "force", 1250.0),
    ("0.723 Gg", "mass", 0.723e6), ("2.13 N/um", "stiffness", 2.13e6),
    ("967167 N s/m", "damping", 967167.0), ("0.9 N s/mm", "damping", 900.0),
    ("1 kHz", "frequency", 1000.0), ("5 /um", "per_length", 5e6), (3, "force", 3.0),
    ("-5 mm", "length", -5e-3), ("1e-3", "length", 1e-3),
])
def test_parse(text, dim, value):
    assert parse(text, dim) == pytest.approx(value, rel=1e-12)


def test_exact_decimal():
    assert parse("10um", "length") == 1e-05


@pytest.mark.parametrize("text,dim,needle", [
    ("10 ms", "length", "is a time"), ("10 furlongs", "length", "not a length"),
    ("abc", "time", "cannot read"), ("nan m", "length", "cannot read"),
])
def test_parse_errors(text, dim, needle):
    with pytest.raises(UnitError, match=needle):
        parse(text, dim)


def test_bool_is_not_a_quantity():
    with pytest.raises(UnitError):
        parse(True, "length")


def test_format_si():
    assert format_si(1e-5, "m") == "10 um"
    assert format_si(0.2, "s") == "200 ms"
