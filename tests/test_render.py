"""What the human reports print for a fitted value: the value when its 95 % interval
determines it, "not determined" when the interval spans decades or is unbounded."""
import math

from nanopos_cli.cli.values import determined, shown


def test_a_value_with_an_interval_of_decades_is_not_determined():
    assert not determined(3240.0, [1.6e-140, 6.6e146])          # a sweep's eq. (3) mass
    assert not determined(2.0e5, [1.391e-10, 2.235e10])         # presliding's k2 on paper
    assert not determined(1.0, [0.0, math.inf])
    assert not determined(math.nan, [0.0, 1.0]) and not determined(None, None)
    assert shown(3240.0, [1.6e-140, 6.6e146], "3240 kg") == "not determined"


def test_a_measured_value_is_printed():
    assert determined(274.9, [270.1, 279.8]) and determined(1.0, None)
    assert determined(-5.0, [-6.0, -4.0])
    assert shown(274.9, [270.1, 279.8], "274.9 N") == "274.9 N"


def test_tables_show_no_empty_column_and_a_plan_reads_as_lines(tmp_path):
    """identify's table drops the sd and note columns no row fills; --dry-run prints the plan
    as indented lines with 6 significant digits, not a Python dict."""
    from clirun import nanopos
    r = nanopos("identify", "--positions", "2", "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    header = next(ln for ln in r.stderr.splitlines() if "parameter (SI" in ln)
    assert "sd" not in header.replace("parameter (SI, slide axis)", "")
    d = nanopos("position", "--target", "10um", "--dry-run")
    assert d.returncode == 0
    assert "{" not in d.stderr and "  adaptive:" in d.stderr
    import re
    assert "p_threshold_m:" in d.stderr
    digits = [t.replace(".", "").lstrip("0") for t in re.findall(r"\d+\.\d+", d.stderr)]
    assert digits and max(map(len, digits)) <= 6
    sw = nanopos("sweep", "--stage", "paper-macro", "--widths", "10ms:200ms:3", "--repeats", "1",
                 "--out", tmp_path)
    assert sw.returncode == 0, sw.stderr
    assert "moving at least | 0 nm" not in sw.stderr.replace("│", "|")
