"""Validation stage, HTML report and ``vscreen run`` (issue 5).

The end-to-end run on the shipped twin checks the paper's pattern (Fig. 26,
Table 2) on the identified models; the report is opened in headless Chromium
(the system's ``chromium``, driven by Playwright) as a reader would see it.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vscreen.pipeline.h5store import code_digest, h5_key, h5_name, vscreen_version
from vscreen.pipeline.ingest import run_ingest
from vscreen.pipeline.validate import run_validation
from vscreen.reports.html import write_report

TWIN = Path(__file__).resolve().parents[1] / "sample_data" / "twin"
PI = math.pi
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def render(html: Path, screenshot: Path) -> dict:
    """Open the report in headless Chromium: console errors, dialogs, images, text."""
    sync_api = pytest.importorskip("playwright.sync_api")
    if CHROMIUM is None:
        pytest.skip("no chromium on PATH (apt-get install chromium)")
    out = {"errors": [], "dialogs": []}
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1200, "height": 900})
        page.on("console", lambda m: out["errors"].append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: out["errors"].append(str(e)))
        page.on("dialog", lambda d: (out["dialogs"].append(d.message), d.dismiss()))
        page.goto(html.resolve().as_uri())
        out["images"] = page.evaluate(
            "Array.from(document.images).map(i => i.complete && i.naturalWidth > 0)"
        )
        out["text"] = page.inner_text("body")
        page.screenshot(path=str(screenshot), full_page=True)
        browser.close()
    return out


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    proc = subprocess.run(
        [sys.executable, "-m", "vscreen.cli.main", "run", str(TWIN), "--out", str(out), "--json"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    return out, json.loads(proc.stdout)


def _nearest(mapping: dict, d: float) -> float:
    return mapping[min(mapping, key=lambda k: abs(float(k) - d))]


@pytest.mark.slow
def test_run_json_record(campaign):
    out, rec = campaign
    assert Path(rec["report"]["html"]) == out / "report.html"
    assert set(rec["stages"]) == {"ingest", "identify_damper", "identify_screen", "validate"}
    assert len(rec["report"]["j_tl"]) == 32
    assert len(rec["report"]["table2"]) == 8
    for row in rec["report"]["table2"]:
        assert set(row) == {
            "dalpha_rad",
            "front_horizontal",
            "front_vertical",
            "rear_horizontal",
            "rear_vertical",
        }
    assert rec["seconds"] < 600
    # python-control's modes of the identified suspension, in Fig. 12's range
    modes = rec["stages"]["identify_screen"]["modes"]
    assert set(modes) == {"x", "z", "phi"}
    assert all(3.0 < m["natural_frequency_hz"] < 6.5 for m in modes.values())


@pytest.mark.slow
def test_paper_pattern_on_the_sample_campaign(campaign):
    _, run = campaign
    rec = run["report"]
    j = {float(k): v for k, v in rec["j_tl"].items()}
    # paper Fig. 26: J_TL ~0.8 at -3/4 pi and 1/4 pi, worst at -pi and 0
    for good in (-0.75 * PI, 0.25 * PI):
        assert _nearest(j, good) >= 0.7
    for bad in (-PI, 0.0):
        assert _nearest(j, bad) <= 0.2
    best = sorted(j, key=j.get)[-4:]
    assert all(min(abs(b + 0.75 * PI), abs(b - 0.25 * PI)) <= PI / 8 + 1e-9 for b in best)
    # Table 2: horizontal dampers track well at -3/4 pi, vertical ones at 1/4 pi
    rows = {round(r["dalpha_rad"] / PI, 3): r for r in rec["table2"]}
    h, v = ("front_horizontal", "rear_horizontal"), ("front_vertical", "rear_vertical")
    at_h, at_v = rows[-0.75], rows[0.25]
    assert min(at_h[k] for k in h) >= 0.9 > max(at_h[k] for k in v)
    assert min(at_v[k] for k in v) >= 0.9 > max(at_v[k] for k in h)
    for k in h:
        assert at_h[k] >= max(r[k] for r in rec["table2"]) - 0.02


@pytest.mark.slow
def test_report_renders_in_chromium(campaign, tmp_path):
    out, _ = campaign
    html = out / "report.html"
    shot = out / "report.png"
    seen = render(html, shot)
    assert seen["errors"] == []
    assert len(seen["images"]) >= 12 and all(seen["images"])
    for text in ("Table 1 equivalent", "Table 2 equivalent", "Fig. 26", "Fig. 4", "SHA-256"):
        assert text in seen["text"]
    assert "not identified: Table 1" not in seen["text"]  # the twin identifies every parameter
    # the build of each stage, as vscreen --version names it
    build = f"{vscreen_version()} (source {code_digest()[:12]})"
    assert seen["text"].count(build) >= 1 + 4  # the report's own line, then each stage's
    assert shot.stat().st_size > 100_000
    # self-contained: no external resource
    src = html.read_text()
    assert 'src="http' not in src and 'href="http' not in src


def test_report_shows_a_prediction(campaign, tmp_path):
    # the twin's damper model applied to records (here the campaign's own: the section
    # and its figure are what is checked), then the report as a person sees it
    from vscreen.pipeline.predict import predict_damper

    out, _ = campaign
    store = tmp_path / "c.h5"
    shutil.copy(out / "campaign.h5", store)
    res = predict_damper(store, store)
    html = tmp_path / "report.html"
    rep = write_report(store, html)
    assert "damper_prediction" in rep.figures
    seen = render(html, tmp_path / "report.png")
    assert seen["errors"] == [] and all(seen["images"])
    assert "Prediction of records not used for fitting" in seen["text"]
    assert f"Worst NRMSE {100 * res.worst_nrmse:.1f} %" in seen["text"]
    assert "MR damper (eq11, Bouc-Wen, Eq. (11) in the paper)" in seen["text"]


@pytest.fixture(scope="module")
def hostile_store(tmp_path_factory):
    """The twin with a sensor and a description that are HTML, ingested and validated."""
    root = tmp_path_factory.mktemp("xss")
    raw = root / "raw"
    shutil.copytree(TWIN, raw, ignore=shutil.ignore_patterns("damper", "truth"))
    man = (raw / "campaign.toml").read_text()
    man = man.replace('id = "S1"', 'id = "<script>alert(1)</script>"')
    man = man.replace(
        'description = "Simulated', 'description = "<img src=x onerror=alert(2)> Simulated'
    )
    # no damper tests: the validation falls back to Table 1 for the dampers
    (raw / "campaign.toml").write_text(man.split("[[damper_test]]")[0])
    store = root / "campaign.h5"
    run_ingest(raw, store)
    run_validation(store, fine_steps=8, frequencies=[3.0, 5.0, 19.2])
    return store


@pytest.mark.slow
def test_user_strings_stay_text(hostile_store, tmp_path):
    html = tmp_path / "report.html"
    res = write_report(hostile_store, html)
    src = html.read_text()
    assert "<script>alert(1)</script>" not in src
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in src
    assert "<img src=x" not in src
    seen = render(html, tmp_path / "report.png")
    assert seen["dialogs"] == [] and seen["errors"] == []
    # shown whole, as text (a '/' in a name must not nest HDF5 groups)
    assert "<script>alert(1)</script>, S2, S3, S4" in seen["text"]
    # what was not identified is said so, in the warnings and Table 1
    assert any("Table 1" in w for w in res.warnings["validate"])
    assert "not identified: Table 1" in seen["text"]


@pytest.mark.slow
def test_dask_executor_gives_the_local_result(hostile_store):
    distributed = pytest.importorskip("distributed")
    kw = {"fine_steps": 8, "frequencies": [3.0, 19.2]}
    local = run_validation(hostile_store, **kw)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True) as cluster:
        remote = run_validation(hostile_store, scheduler=cluster.scheduler_address, **kw)
    assert remote.j_tl == pytest.approx(local.j_tl, abs=1e-12)
    assert remote.table2 == local.table2


@given(st.text(min_size=1))
def test_h5_key_round_trip(name):
    key = h5_key(name)
    assert "/" not in key and key not in (".", "")
    assert h5_name(key) == name


def test_report_needs_a_campaign_store(tmp_path):
    from vscreen.pipeline.h5store import StoreError

    with pytest.raises(StoreError, match="no such store"):
        write_report(tmp_path / "missing.h5", tmp_path / "r.html")


@pytest.mark.slow
def test_report_refuses_a_stale_validation_and_validates_on_request(tmp_path):
    """`vscreen report` never validates silently: it names the command, or runs it with
    --validate (and then the stored record says what model it validated)."""
    from vscreen.pipeline.h5store import StoreError, open_campaign, read_record
    from vscreen.pipeline.validate import ValidationResult
    from vscreen.reports.campaign import report_campaign

    store = tmp_path / "c.h5"
    raw = tmp_path / "raw"
    shutil.copytree(TWIN, raw, ignore=shutil.ignore_patterns("damper", "truth"))
    (raw / "campaign.toml").write_text(
        (raw / "campaign.toml").read_text().split("[[damper_test]]")[0]
    )
    run_ingest(raw, store)
    cmd = [sys.executable, "-m", "vscreen.cli.main", "report", "--store", str(store)]
    proc = subprocess.run([*cmd, "-o", str(tmp_path / "r.html")], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "has no validation" in proc.stderr and "vscreen validate" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "r.html").exists()
    with pytest.raises(StoreError, match="no validation"):
        write_report(store, tmp_path / "r.html")
    # with the flag the chain runs (here through the importable function, smaller sweep)
    run_validation(store, fine_steps=8, frequencies=[3.0, 19.2])
    res = report_campaign(store, tmp_path / "r.html", validate=True)
    assert res.validation is None  # already current: not run again
    assert res.report.html.exists()
    with open_campaign(store) as h5:
        assert read_record(h5, "validation", ValidationResult).model.fs == 1000.0


def test_a_log_axis_is_labelled_in_numbers_under_the_reports_literal_text():
    # before: the frequency response's ticks read "$\mathdefault{10^{1}}$" in the report
    import matplotlib.pyplot as plt

    from vscreen.reports.figures import log_y

    with plt.rc_context({"text.parse_math": False}):
        fig, ax = plt.subplots()
        ax.plot([1, 2, 3], [0.02, 1.0, 30.0])
        log_y(ax)
        fig.canvas.draw()
        labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
        plt.close(fig)
    assert labels and not any("$" in t for t in labels)
    assert {"0.1", "1", "10"} <= set(labels)
