"""``vscreen run``: ingest, identify the damper and the screen, validate, report — in one go."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import h5py

from vscreen.identification.params import ModelParams
from vscreen.pipeline.identify import identify_damper, identify_screen
from vscreen.pipeline.ingest import run_ingest
from vscreen.pipeline.validate import run_validation
from vscreen.reports.html import ReportResult, write_report

__all__ = ["CampaignResult", "run_campaign"]


@dataclass(frozen=True)
class CampaignResult:
    """Each stage's record, and the report's."""

    stages: dict[str, dict]
    report: ReportResult
    seconds: float

    def to_json(self) -> dict:
        return {**self.report.to_json(), "stages": self.stages, "seconds": self.seconds}


def run_campaign(
    raw_dir: str | Path,
    out_dir: str | Path = "vscreen-out",
    params: ModelParams | None = None,
    scheduler: str | None = None,
    command: str = "",
    log=None,
) -> CampaignResult:
    """Run every stage on a raw campaign folder; the store and the report go to ``out_dir``.

    Stages the campaign cannot feed (no damper tests, no screen runs) are
    skipped and say so in their record; the validation then uses Table 1 for
    what was not identified. A twin's ``truth/truth.toml`` beside the raw files,
    if present, is shown in the report's Table 1 (ingest never reads it).
    """
    t0 = time.perf_counter()
    raw_dir, out_dir = Path(raw_dir), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    store = out_dir / "campaign.h5"
    log = log or (lambda msg: None)
    stages: dict[str, dict] = {}
    log(f"ingest {raw_dir}")
    ing = run_ingest(raw_dir, store, command=command)
    stages["ingest"] = ing.to_json()
    with h5py.File(store, "r") as h5:
        has = {k: k in h5 and len(h5[k]) > 0 for k in ("damper_tests", "screen_runs")}
    if has["damper_tests"]:
        log("identify damper")
        stages["identify_damper"] = identify_damper(store, command=command).to_json()
    else:
        stages["identify_damper"] = {"skipped": "the campaign has no damper tests"}
    if has["screen_runs"]:
        log("identify screen")
        stages["identify_screen"] = identify_screen(store, params, command=command).to_json()
    else:
        stages["identify_screen"] = {"skipped": "the campaign has no screen runs"}
    log("validate")
    stages["validate"] = run_validation(
        store, params, scheduler=scheduler, command=command
    ).to_json()
    truth = raw_dir / "truth" / "truth.toml"
    log("report")
    rep = write_report(
        store, out_dir / "report.html", truth if truth.exists() else None, command=command
    )
    return CampaignResult(stages=stages, report=rep, seconds=time.perf_counter() - t0)
