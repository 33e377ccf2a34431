"""`nanopos report` on the run directory of every experiment command and of a campaign: one
self-contained page with the plan, the result, at least one embedded figure, and no external
reference (parsed, not grepped)."""
import json
from html.parser import HTMLParser
from pathlib import Path

import pytest
import yaml

from clirun import nanopos

RUNS = {
    "pulse": ["pulse"],
    "position": ["position", "--target", "10um"],
    "position-runs": ["position", "--target", "10um", "--runs", "4", "--workers", "1"],
    "sweep": ["sweep", "--widths", "10ms,50ms", "--repeats", "2", "--workers", "1"],
    "identify": ["identify", "--positions", "2"],
    "presliding": ["presliding"],
    "track": ["track", "--stage", "paper"],
    "breakaway": ["breakaway", "--dwells", "0.5s,2s", "--repeats", "2"],
}


class Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags, self.refs, self.images, self.headings, self._h = [], [], [], [], False

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        a = dict(attrs)
        for key in ("src", "href"):
            if key in a:
                self.refs.append(a[key])
        if tag == "img":
            self.images.append(a.get("src", ""))
        self._h = tag in ("h1", "h2")

    def handle_data(self, data):
        if self._h:
            self.headings.append(data.strip())
            self._h = False


def _page(run_dir) -> Page:
    r = nanopos("report", str(run_dir), "--json")
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    text = Path(out["report"]).read_text(encoding="utf-8")
    p = Page()
    p.feed(text)
    p.text = text
    return p


def _campaign(tmp_path) -> list[str]:
    spec = tmp_path / "campaign.yaml"
    spec.write_text(yaml.safe_dump({
        "kind": "campaign", "base": "position", "stage": "paper", "seeds": 2, "seed": 1,
        "spec": {"target": "10 um"},
        "design": {"kind": "grid", "factors": {"stage.sensor.noise_rms": ["3 nm", "6 nm"]}}}))
    return ["campaign", str(spec), "--workers", "1"]


@pytest.mark.parametrize("name", [*RUNS, "campaign"])
def test_the_page_of_a_run_is_whole_and_self_contained(name, tmp_path):
    args = _campaign(tmp_path) if name == "campaign" else RUNS[name]
    r = nanopos(*args, "--json", "--out", tmp_path / "runs")
    assert r.returncode == 0, r.stderr[-2000:]
    run_dir = json.loads(r.stdout)["run_dir"]
    page = _page(run_dir)
    assert {"What was run", "Result", "Figures", "Files"} <= set(page.headings), page.headings
    assert "the plan: spec and stage profile" in page.text
    assert page.images and all(s.startswith("data:image/png;base64,") for s in page.images)
    # nothing outside the page and its folder: no scheme, no absolute or parent path
    external = [u for u in page.refs if ":" in u.split("/")[0] and not u.startswith("data:")
                or u.startswith(("/", "..", "//"))]
    assert not external, external
    assert not {"script", "link", "iframe"} & set(page.tags)
    for ref in page.refs:
        if not ref.startswith("data:"):
            assert (Path(run_dir) / ref).is_file(), ref


def test_an_interrupted_run_says_so(tmp_path):
    from nanopos_cli.io.records import RunWriter
    rw = RunWriter(tmp_path, "sweep", spec_text=None, resolved={"kind": "sweep"},
                   identity={"backend": "sim"}, seed=0)
    rw.append({"time_s": [0.1, 0.2], "displacement_m": [1e-9, 2e-9]})
    rw.abort("interrupted", "interrupted by the user")
    page = _page(rw.dir)
    assert "Warnings" in page.headings and "status interrupted" in page.text
    assert page.images                               # the journal at a glance


def test_not_a_run_directory_is_one_line(tmp_path):
    r = nanopos("report", str(tmp_path))
    assert r.returncode == 2 and "not a run directory" in r.stderr
