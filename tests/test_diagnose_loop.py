"""The loop closed: a motion record of a stage with an undeclared friction ripple, diagnosed,
and positioning with the augmented model against the declared one (same seeds)."""
import json
from pathlib import Path

import numpy as np
import pytest

from clirun import nanopos
from nanopos_cli.config.loading import packaged_experiments

pytestmark = pytest.mark.slow

EXPERIMENTS = packaged_experiments()          # the shipped specs, as installed


@pytest.fixture(scope="module")
def diagnosed(tmp_path_factory):
    out = tmp_path_factory.mktemp("loop")
    r = nanopos("track", "--spec", str(EXPERIMENTS / "track-paper-ripple.yaml"),
                "--json", "--out", str(out))
    assert r.returncode == 0, r.stderr
    rec = json.loads(r.stdout)
    assert rec["saturated_fraction"] == 0.0
    r = nanopos("diagnose", "--data", rec["samples_file"], "--stage", "paper-ripple", "--json",
                "--out", str(out))
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout), out


def test_ripple_found(diagnosed):
    s, _ = diagnosed
    assert [e["name"] for e in s["effects"]][:1] == ["position_periodic"]
    p = s["effects"][0]["params"]
    assert p["amplitude"] == pytest.approx(0.2, rel=0.10)       # experiments/stages/paper-ripple
    assert p["period_m"] == pytest.approx(1e-3, rel=0.02)
    assert s["heldout_rms_after"] < 0.5 * s["heldout_rms_before"]
    assert Path(s["augmented_model"]).exists()


def test_augmented_model_positions_better(diagnosed):
    s, out = diagnosed
    res = {}
    for name, extra in (("declared", []), ("augmented", ["--model", s["augmented_model"]])):
        r = nanopos("position", "--stage", "paper-ripple", "--target", "10um", "--runs", "40",
                    "--seed", "1000", "--json", "--out", str(out), *extra)
        assert r.returncode == 0, r.stderr
        res[name] = json.loads(r.stdout)["controllers"]["adaptive"]
    d, a = res["declared"], res["augmented"]
    # the declared model's pulses are too weak where the ripple raises friction: its
    # controller has to find that out (pulses that do not break away, then a higher
    # amplitude); the augmented model sizes them for the local friction from the start
    assert a["success_rate_20nm"] >= max(0.95, d["success_rate_20nm"])
    assert a["pulses_p95"] < d["pulses_p95"]
    assert a["settle_time_p95_s"] < d["settle_time_p95_s"]


def test_model_with_both_declared_and_undeclared_is_refused(tmp_path):
    import yaml
    prof = yaml.safe_load((EXPERIMENTS / "stages" / "paper-ripple.yaml").read_text())
    prof["effects"] = {"position_periodic": prof["undeclared"]["position_periodic"]}
    p = tmp_path / "both.yaml"
    p.write_text(yaml.safe_dump(prof))
    r = nanopos("position", "--stage", str(p), "--target", "10um", "--out", str(tmp_path))
    assert r.returncode == 2
    assert "both declared" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not any(tmp_path.glob("*position*"))


def test_bad_model_file_refused_before_anything_moves(tmp_path):
    r = nanopos("position", "--target", "10um", "--model", str(tmp_path / "missing.yaml"),
                "--out", str(tmp_path))
    assert r.returncode == 2 and "missing.yaml" in r.stderr
    assert not any(tmp_path.glob("*position*"))


def test_track_beyond_travel_refused(tmp_path):
    spec = (EXPERIMENTS / "track-paper-ripple.yaml").read_text().replace(
        "span: 8 mm", "span: 20 mm")
    p = tmp_path / "t.yaml"
    p.write_text(spec)
    r = nanopos("track", "--spec", str(p), "--out", str(tmp_path))
    assert r.returncode != 0 and "travel" in r.stderr.lower()
    assert not any(tmp_path.glob("*track*"))


def test_periodogram_matches_scipy():
    from scipy.signal import lombscargle as reference

    from nanopos_cli.diagnose.periodogram import lombscargle_grid
    rng = np.random.default_rng(1)
    x = np.sort(rng.uniform(0, 0.24, 800))
    y = np.sin(2 * np.pi * x / 5e-3) + rng.normal(0, 1, x.size)
    y -= y.mean()
    # the diagnosis' grid: blocks of equal steps, each sample's phase rotated along a block
    wg, pg = lombscargle_grid(x, y, 2 * np.pi / 0.08, 2 * np.pi / 1e-3, 500)
    assert len(wg) == 500 and np.all(np.diff(wg) > 0)
    assert np.isclose(wg[0], 2 * np.pi / 0.08) and wg[-1] < 2 * np.pi / 1e-3
    assert np.allclose(pg, reference(x, y, wg, normalize=True), atol=1e-12)
    assert abs(2 * np.pi / wg[np.argmax(pg)] - 5e-3) < 5e-5


def test_least_squares_by_the_scaled_normal_equations_match_an_svd():
    """selection.lstsq and cv_rms (Gram matrices, scaled columns) against numpy's SVD on the
    rows themselves, on a design with columns in very different units, a column with no
    data in one fold and a duplicated column (rank deficient: the minimum-norm rule)."""
    from nanopos_cli.diagnose.selection import cv_rms, fold_blocks, lstsq
    rng = np.random.default_rng(3)
    n = 5000
    v = rng.normal(0, 1e-3, n)
    X = np.column_stack([np.ones(n), np.sign(v), v, 1e4 * rng.normal(size=n), np.zeros(n)])
    X[:200, 4] = rng.normal(size=200)              # data only at the start (one fold's)
    X = np.column_stack([X, X[:, 2]])              # a duplicate: rank deficient
    y = X[:, :4] @ [1.0, 2.0, 3e3, 1e-4] + rng.normal(0, 0.1, n)
    ref = np.linalg.lstsq(X, y, rcond=None)[0]
    assert np.allclose(X @ lstsq(X, y), X @ ref, rtol=0, atol=1e-9)
    assert np.allclose(lstsq(X, y), ref, rtol=1e-8, atol=1e-12)

    def cv_svd(X, y, k=5):
        sse = 0.0
        for test in fold_blocks(len(y), k):
            train = np.setdiff1d(np.arange(len(y)), test)
            e = y[test] - X[test] @ np.linalg.lstsq(X[train], y[train], rcond=None)[0]
            sse += float(e @ e)
        return (sse / len(y)) ** 0.5
    assert cv_rms(X, y) == pytest.approx(cv_svd(X, y), rel=1e-9)
    # forward selection's scores of candidate columns Z beside a round's design (Round: from
    # cross products, no stacked copy) are those of the stacked design
    from nanopos_cli.diagnose.selection import Round
    rss = float(np.sum((y - X @ ref) ** 2))
    for split in (2, 3, 4):
        rnd = Round(X[:, :split], y, 5)
        assert rnd.rss(X[:, split:]) == pytest.approx(rss, rel=1e-9)
        assert rnd.cv(X[:, split:]) == pytest.approx(cv_svd(X, y), rel=1e-9)
        assert np.allclose(X @ rnd.beta(X[:, split:]), X @ ref, rtol=0, atol=1e-9)
    # several candidates scored in one batch are each scored as if alone; a subset of the
    # round's columns, the extended round and its residual are those of the designs stacked
    rnd = Round(X[:, :2], y, 5)
    Zs = [X[:, 2:3], X[:, 2:4], X[:, 3:6], np.empty((n, 0))]
    for Z, r_b, cv_b in zip(Zs, rnd.rss_many(Zs), rnd.cv_many(Zs)):
        D = np.column_stack([X[:, :2], Z])
        e = y - D @ np.linalg.lstsq(D, y, rcond=None)[0]
        assert r_b == pytest.approx(float(e @ e), rel=1e-9)
        assert cv_b == pytest.approx(cv_svd(D, y), rel=1e-9)
    wide = Round(X, y, 5)
    for keep in ([0, 2, 3], [1, 3], [0, 1, 2, 3, 4]):
        assert wide.cv_columns(keep) == pytest.approx(cv_svd(X[:, keep], y), rel=1e-9)
    grown = rnd.extended(Zs[2])
    assert np.array_equal(grown.X, X[:, [0, 1, 3, 4, 5]])
    assert grown.cv(np.empty((n, 0))) == pytest.approx(cv_svd(grown.X, y), rel=1e-9)
    D = grown.X
    assert np.allclose(grown.residual(), y - D @ np.linalg.lstsq(D, y, rcond=None)[0],
                       rtol=0, atol=1e-9)


def test_local_model_uses_declared_effects_only():
    from nanopos_cli.config.loading import load_profile
    from nanopos_cli.config.profile import UndeclaredSpec
    from nanopos_cli.control.local_model import local_model
    base = load_profile("paper").model
    spring = {"preload_spring": {"stiffness": 2000.0, "rest_position": -0.01}}
    hidden = base.model_copy(update={"undeclared": UndeclaredSpec.model_validate(spring)})
    known = base.model_copy(update={"effects": UndeclaredSpec.model_validate(spring)})
    assert local_model(hidden, 0.0).bias_N == 0.0          # the controller cannot know it
    m = local_model(known, 0.0)
    assert m.bias_N == pytest.approx(20.0)                   # cancels -k (x - x0) = -20 N
    ripple = load_profile("paper-ripple").model
    assert local_model(ripple, 0.0).static_N == base.friction.static   # undeclared ripple
    decl = ripple.model_copy(update={"effects": ripple.undeclared,
                                     "undeclared": UndeclaredSpec()})
    assert local_model(decl, 0.0).static_N == pytest.approx(1.2 * base.friction.static)
