"""The one place that chains stages: `vscreen run` (all of them) and `vscreen report --validate`.

Each stage reads what the one before it wrote to the campaign store, so any of
them can be run again on its own; only this module runs several in a row.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from vscreen.model.params import ModelParams
from vscreen.model.records import JsonRecord
from vscreen.pipeline.h5store import open_campaign
from vscreen.pipeline.identify import identify_damper, identify_screen
from vscreen.pipeline.ingest import run_ingest
from vscreen.pipeline.validate import ValidationResult, run_validation, validation_is_current
from vscreen.reports.html import ReportResult, write_report

__all__ = ["CampaignResult", "ReportRun", "report_campaign", "run_campaign"]


@dataclass(frozen=True)
class CampaignResult(JsonRecord):
    """Each stage's record (or why it was skipped), and the report's."""

    stages: dict[str, dict]
    report: ReportResult
    seconds: float
    stage_seconds: dict[str, float]
    """Wall time of each stage that ran [s]."""


@dataclass(frozen=True)
class ReportRun(JsonRecord):
    """What ``vscreen report`` did: the report, and the validation when it ran one."""

    report: ReportResult
    validation: ValidationResult | None


def report_campaign(
    store: str | Path,
    output: str | Path,
    truth: Path | None = None,
    base: ModelParams | None = None,
    validate: bool = False,
    scheduler: str | None = None,
    command: str = "",
    progress=None,
) -> ReportRun:
    """Write the report; with ``validate``, run the validation first when it is not current."""
    validation = None
    if validate and not validation_is_current(store, base):
        validation = run_validation(
            store, base, scheduler=scheduler, progress=progress, command=command
        )
    report = write_report(store, output, truth, command=command, base=base)
    return ReportRun(report=report, validation=validation)


def run_campaign(
    raw_dir: str | Path,
    out_dir: str | Path = "vscreen-out",
    params: ModelParams | None = None,
    scheduler: str | None = None,
    command: str = "",
    log=None,
    free_n: bool = False,
    model: str = "eq11",
) -> CampaignResult:
    """Run every stage on a raw campaign folder; the store and the report go to ``out_dir``.

    Stages the campaign cannot feed (no damper tests, no screen runs) are
    skipped and say so in their record; the validation then uses Table 1 for
    what was not identified. A twin's ``truth/truth.toml`` beside the raw files,
    if present, is shown in the report's Table 1 (ingest never reads it).
    ``free_n`` fits the Bouc-Wen exponent too; ``model`` is the damper class
    (``identify --model``: eq11, eq11tanh, spencer, eq11play or auto).
    """
    t0 = time.perf_counter()
    raw_dir, out_dir = Path(raw_dir), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    store = out_dir / "campaign.h5"
    log = log or (lambda msg: None)
    stages: dict[str, dict] = {}
    seconds: dict[str, float] = {}

    def stage(name: str, label: str, func):
        log(label)
        ts = time.perf_counter()
        out = func()
        seconds[name] = time.perf_counter() - ts
        return out

    stages["ingest"] = stage(
        "ingest", f"ingest {raw_dir}", lambda: run_ingest(raw_dir, store, command=command).to_json()
    )
    with open_campaign(store) as h5:
        has = {k: k in h5 and len(h5[k]) > 0 for k in ("damper_tests", "screen_runs")}
    if has["damper_tests"]:
        stages["identify_damper"] = stage(
            "identify_damper",
            "identify damper",
            lambda: identify_damper(store, free_n=free_n, command=command, model=model).to_json(),
        )
    else:
        stages["identify_damper"] = {"skipped": "the campaign has no damper tests"}
    if has["screen_runs"]:
        stages["identify_screen"] = stage(
            "identify_screen",
            "identify screen",
            lambda: identify_screen(store, params, command=command).to_json(),
        )
    else:
        stages["identify_screen"] = {"skipped": "the campaign has no screen runs"}
    stages["validate"] = stage(
        "validate",
        "validate",
        lambda: run_validation(store, params, scheduler=scheduler, command=command).to_json(),
    )
    truth = raw_dir / "truth" / "truth.toml"
    rep = stage(
        "report",
        "report",
        lambda: write_report(
            store,
            out_dir / "report.html",
            truth if truth.exists() else None,
            command=command,
            base=params,
        ),
    )
    return CampaignResult(
        stages=stages, report=rep, seconds=time.perf_counter() - t0, stage_seconds=seconds
    )
