"""``vscreen report``: one self-contained HTML page from a campaign store.

Rendered from a Jinja2 template with autoescaping on, so that every string
that comes from a user's files (manifest names, descriptions, warnings) stays
text. Figures are PNGs embedded as data URIs: the file is viewable offline.
"""

from __future__ import annotations

import dataclasses as dc
import json
import os
import sys
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import h5py
from jinja2 import Environment, PackageLoader, select_autoescape

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from vscreen.identification.fitrecord import FitParameter
from vscreen.identification.screen_fit import FITTED, fitted_unit, fitted_value
from vscreen.model.boucwen import invariants
from vscreen.model.dampers import MODEL_CLASSES
from vscreen.model.params import MACHINE_KEYS, ModelParams, dotted_info, get_dotted, in_tables
from vscreen.model.records import JsonRecord
from vscreen.model.screen import DAMPER_NAMES
from vscreen.pipeline.atomic import atomic_path
from vscreen.pipeline.h5store import (
    StoreError,
    build_label,
    code_digest,
    current_warnings,
    h5_name,
    inputs_changed,
    machine_of,
    open_campaign,
    read_record,
    vscreen_version,
)
from vscreen.pipeline.identify import (
    DamperIdentification,
    ScreenIdentification,
    comparable_bic,
    record_temperatures,
)
from vscreen.pipeline.paramfile import load_params, params_from_dict
from vscreen.pipeline.predict import DamperPrediction, prediction_is_stale
from vscreen.pipeline.validate import ValidationResult, validation_is_current
from vscreen.reports.figures import all_figures

__all__ = ["ReportResult", "load_truth", "write_report"]

INVARIANTS = {
    "hysteretic_force": "hysteretic_force_n",
    "yield_displacement": "yield_displacement_m",
    "shape": "shape",
    "viscous": "viscous_ns_per_m",
}
"""Eq. (11)'s identified invariants and their keys in :func:`~vscreen.model.boucwen.invariants`
(Table 1's damper rows)."""


@dataclass(frozen=True)
class ReportResult(JsonRecord):
    """What ``vscreen report`` wrote."""

    html: Path
    """The report file."""
    j_tl: dict[float, float]
    """Semi-active J_TL (Eq. 14) by Delta alpha [rad]."""
    table2: list[dict[str, float]]
    warnings: dict[str, list[str]]
    """Warnings by stage (ingest, identify damper, identify screen, validate)."""
    figures: tuple[str, ...]


def load_truth(path: Path) -> ModelParams:
    """Model parameters to compare with: a twin's ``truth.toml`` ([model]) or a parameter file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise StoreError(f"{path}: cannot read the truth file ({exc})") from None
    return params_from_dict(data["model"]) if "model" in data else load_params(path)


def _fmt(v, digits: int = 4) -> str:
    if v is None:
        return "—"
    if isinstance(v, float) and v != v:
        return "n/a"
    return f"{v:.{digits}g}"


def _err(value, truth) -> str:
    if value is None or truth is None or not truth:
        return "—"
    return f"{100 * (value / truth - 1):+.1f} %"


def _build(attrs) -> str:
    """The build that wrote a store or a stage, from its attributes."""
    return build_label(str(attrs.get("vscreen_version", "")), str(attrs.get("vscreen_code", "")))


def _source(p: FitParameter) -> str:
    return (
        "identified"
        + ("" if p.determined else ", poorly determined by the data")
        + (", at bound" if p.at_bound else "")
    )


_TABLE1_DEFAULT = "Table 1 default, not measured"


def _machine_rows(machine: ModelParams, given: dict, truth: ModelParams | None) -> list[dict]:
    """The fixed parameters of the screen: from the manifest's [machine], or Table 1's."""
    paper, rows = ModelParams(), []
    for key in MACHINE_KEYS:
        value, tv = get_dotted(machine, key), get_dotted(truth, key) if truth else None
        rows.append(
            {
                "name": key,
                "unit": dotted_info(key)["unit"],
                "value": _fmt(value),
                "stderr": "—",
                "paper": _fmt(get_dotted(paper, key)),
                "truth": _fmt(tv),
                "error": _err(value, tv),
                "source": "manifest [machine]" if in_tables(given, key) else _TABLE1_DEFAULT,
            }
        )
    return rows


def _table1(
    screen: ScreenIdentification | None,
    damper: DamperIdentification | None,
    truth: ModelParams | None,
    machine: tuple[ModelParams, dict] | None = None,
) -> list[dict]:
    paper = ModelParams()
    rows = _machine_rows(*machine, truth) if machine else []
    identified = screen.parameters if screen else {}
    for key in FITTED:
        p = identified.get(key)
        tv = fitted_value(truth, key) if truth else None
        value = p.value if p else fitted_value(paper, key)
        rows.append(
            {
                "name": key,
                "unit": fitted_unit(key),
                "value": _fmt(value),
                "stderr": _fmt(p.stderr, 2) if p else "—",
                "paper": _fmt(fitted_value(paper, key)),
                "truth": _fmt(tv),
                "error": _err(value, tv) if p else "—",
                "source": _source(p) if p else "not identified: Table 1",
            }
        )
    fits = damper.fits if damper else ()
    # Table 1 has the paper's damper at 0 A and 1 A: no counterpart at other levels, nor
    # for a damper driven by a voltage
    at = {0.0: "lb", 1.0: "ub"} if damper and damper.level_unit == "A" else {}
    for fit in fits:
        bound = at.get(round(fit.current_a, 6))
        ref = invariants(getattr(paper.damper, bound)) if bound else {}
        tru = invariants(getattr(truth.damper, bound)) if bound and truth else {}
        # Eq. (11)'s invariants first (Table 1 has them), then the class's own parameters
        order = [n for n in INVARIANTS if n in fit.parameters]
        order += [n for n in fit.parameters if n not in INVARIANTS]
        for name in order:
            p = fit.parameters[name]
            inv_key = INVARIANTS.get(name)
            cases = f" (cases {_fmt(p.case_stderr, 2)})" if p.case_stderr is not None else ""
            rows.append(
                {
                    "name": f"damper {fit.current_a:g} {damper.level_unit}: {name}",
                    "unit": p.unit,
                    "value": _fmt(p.value),
                    "stderr": _fmt(p.stderr, 2) + cases,
                    "paper": _fmt(ref.get(inv_key)),
                    "truth": _fmt(tru.get(inv_key)),
                    "error": _err(p.value, tru.get(inv_key)),
                    "source": _source(p),
                }
            )
    if not fits:
        rows.append(
            {
                "name": "damper (0 A, 1 A)",
                "unit": "",
                "value": "—",
                "stderr": "—",
                "paper": "Table 1",
                "truth": "—",
                "error": "—",
                "source": "not identified: Table 1",
            }
        )
    return rows


def _pi(d: float) -> str:
    return f"{d / 3.141592653589793:+.2f} π"


def write_report(
    store: str | Path = "campaign.h5",
    output: str | Path = "report.html",
    truth: Path | ModelParams | None = None,
    command: str = "",
    base: ModelParams | None = None,
) -> ReportResult:
    """Render the store's campaign, identification and validation into one HTML file.

    The store's validation must be current: made with the model the store now
    identifies (and ``base``, Table 1 by default, for the rest); otherwise a
    :class:`StoreError` says how to make one. A store without screen runs and without
    a validation (a damper bench campaign, a ``vscreen predict`` test store) is
    reported without one: its damper records, fits and predictions.
    """
    store, output = Path(store), Path(output)
    if truth is not None and not isinstance(truth, ModelParams):
        truth = load_truth(truth)
    with open_campaign(store) as h5:
        validated, runs = "validation" in h5, len(h5.get("screen_runs", {}))
    if (validated or runs) and not validation_is_current(store, base):
        why = "has a stale validation" if validated else "has no validation"
        raise StoreError(
            f"{store}: the store {why} (made before the latest identification, or with "
            f"other parameters); run vscreen validate --store {store}"
            + ("" if base is None else " --params ...")
            + ", or vscreen report --validate"
        )
    with open_campaign(store) as h5:
        ctx = _context(h5, store, truth)
        figures = all_figures(h5)
    env = Environment(
        loader=PackageLoader("vscreen.reports", "templates"),
        autoescape=select_autoescape(["html", "j2"], default=True),
    )
    html = env.get_template("report.html.j2").render(
        **ctx, figures=figures, command=command, truth=truth is not None
    )
    output.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(output) as tmp:
        tmp.write_text(html, encoding="utf-8")
    return ReportResult(
        html=output,
        j_tl=ctx["j_tl"],
        table2=ctx["table2_json"],
        warnings=ctx["warnings"],
        figures=tuple(f.key for f in figures),
    )


def _pct(v: float | None) -> str:
    return "—" if v is None else f"{100 * v:.1f} %"


def _candidates(damper: DamperIdentification) -> list[dict]:
    """One row per class tried: its score and its mean train / leave-one-out / held-out NRMSE."""
    kinds = dict.fromkeys(k for c in damper.candidates.values() for k in c)
    bics = [comparable_bic(c) for c in damper.candidates.values()]
    rows = []
    for kind in kinds:
        fits = [c[kind] for c in damper.candidates.values() if kind in c]

        unseen = [x for f in fits for d in (f.holdout_nrmse, f.heldout_nrmse) for x in d.values()]

        def mean(attr, fits=fits):
            v = [x for f in fits for x in getattr(f, attr).values()]
            return float(sum(v) / len(v)) if v else None

        rows.append(
            {
                "kind": kind,
                "description": MODEL_CLASSES.get(kind, ""),
                "chosen": kind == damper.model_class,
                "train": _pct(mean("record_nrmse")),
                "loo": _pct(mean("holdout_nrmse")),
                "heldout": _pct(mean("heldout_nrmse")),
                "worst": _pct(max(unseen, default=None)),
                "bic": _fmt(sum(b[kind] for b in bics if kind in b) / len(fits), 5),
                "k": len(fits[0].parameters),
            }
        )
    return rows


def _context(h5: h5py.File, store: Path, truth: ModelParams | None) -> dict:
    screen = read_record(h5, "identification/screen", ScreenIdentification)
    damper = read_record(h5, "identification/damper", DamperIdentification)
    val = read_record(h5, "validation", ValidationResult)
    runs = list(h5.get("screen_runs", {}))
    sensors = sorted({h5_name(s) for r in runs for s in h5[f"screen_runs/{r}/sensors"]})
    warnings = {"ingest": json.loads(h5.attrs.get("warnings_json", "[]"))}
    machine = machine_of(h5) if runs else None
    # the files' state now; a stage run after the edit has said so already, and one run
    # before an ingest that kept its result (or before an edit was reverted) is outdated
    stale = inputs_changed(h5)
    for name, rec in (("identify damper", damper), ("identify screen", screen), ("validate", val)):
        if rec is not None:
            warnings[name] = current_warnings(rec.warnings, stale)
    report = [stale if not any(stale in w for ws in warnings.values() for w in ws) else ""]
    if "damper_tests" in h5 and damper is None and "prediction/damper" not in h5:
        # a re-ingest of changed files removes the old data's results: say what is missing
        report.append(
            "the store holds damper records but no damper model fitted to them or "
            f"prediction of them: run vscreen identify --target damper --store {store} "
            "(or vscreen predict) first for its fits and overlays"
        )
    report.append(prediction_is_stale(h5))
    if any(report):
        warnings["report"] = [w for w in report if w]
    table2 = [
        {
            "label": _pi(r["dalpha_rad"]),
            "jft": [r[d] for d in DAMPER_NAMES],
            "j_tl": val.j_tl[min(val.j_tl, key=lambda d, r=r: abs(d - r["dalpha_rad"]))],
        }
        for r in (val.table2 if val else ())
    ]
    passive = [
        {"label": {"none": "no dampers"}.get(k, f"dampers at constant {k}"), **v}
        for k, v in (val.passive if val else {}).items()
    ] + [{"label": f"active, Δα = {_pi(k)}", **v} for k, v in (val.active if val else {}).items()]
    fits = damper.fits if damper else ()
    joint = damper is not None and damper.level_lag_s is not None
    if joint:  # one fit at both levels: its records once
        fits = fits[:1]
    temps = record_temperatures(h5)
    damper_fit = [
        {
            "current": (
                f"{damper.fits[0].current_a:g}–{damper.fits[-1].current_a:g}, switching"
                if joint
                else f"{fit.current_a:g}"
            ),
            "record": rec,
            "nrmse": _pct(fit.record_nrmse.get(rec)) if rec in fit.record_nrmse else "not fitted",
            "holdout": _pct(fit.holdout_nrmse.get(rec, fit.heldout_nrmse.get(rec))),
            "floor": _pct(
                a.floor_nrmse if (a := damper.agreement.get(fit.current_a, {}).get(rec)) else None
            ),
            "converged": "yes" if fit.success else "NO",
            "fade": (
                "—"
                if (d := damper.force_fade.get(fit.current_a, {}).get(rec)) is None
                else f"{100 * d:+.1f} %"
            ),
            "temperature": (
                "—"
                if (t := temps.get(round(fit.current_a, 6), {}).get(rec)) is None
                else f"{t:.1f}"
            ),
        }
        for fit in fits
        for rec in (*fit.record_nrmse, *fit.heldout_nrmse)
    ]
    candidates = _candidates(damper) if damper else []
    prediction = read_record(h5, "prediction/damper", DamperPrediction)
    if prediction is not None:
        now = current_warnings(prediction.warnings, stale)
        prediction = dc.replace(prediction, warnings=tuple(now))
    screen_fit = [
        {
            "name": name,
            "t_on": f.t_on,
            "t_off": f.t_off,
            "t_off_se": f.t_off_stderr,
            "cells": [_fmt(f.parameters[k].value) for k in FITTED],
            "rms": _fmt(f.rms, 3),
            "converged": "yes" if f.success else "NO",
        }
        for name, f in (screen.runs if screen else {}).items()
    ]
    stages = [
        {
            "name": "ingest",
            "command": h5.attrs.get("command", ""),
            "version": _build(h5.attrs),
        }
    ] + [
        {
            "name": name,
            "command": h5[g].attrs.get("command", ""),
            "version": _build(h5[g].attrs),
        }
        for name, g in (
            ("identify damper", "identification/damper"),
            ("identify screen", "identification/screen"),
            ("validate", "validation"),
            ("predict damper", "prediction/damper"),
        )
        if g in h5
    ]
    return {
        "campaign": {
            "name": h5.attrs.get("campaign", store.stem),
            "description": h5.attrs.get("description", ""),
            "screen_runs": [h5_name(r) for r in runs],
            "damper_tests": [h5_name(d) for d in h5.get("damper_tests", {})],
            "sensors": sensors,
        },
        "store": os.fspath(store),
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "version": build_label(vscreen_version(), code_digest()),
        "warnings": warnings,
        "table1": _table1(screen, damper, truth, machine),
        "table2": table2,
        "validated": val is not None,
        "identified": damper is not None or screen is not None,
        "table2_json": val.table2 if val else [],
        "j_tl": val.j_tl if val else {},
        "mse_ft_max": val.mse_ft_max if val else None,
        "dampers": DAMPER_NAMES,
        "passive": passive,
        "damper_fit": damper_fit,
        "damper_temperatures": bool(temps),
        "damper_fades": bool(damper and damper.force_fade),
        "damper_class": (
            f"{damper.model_class}, {MODEL_CLASSES.get(damper.model_class, '')}" if damper else ""
        ),
        "level_unit": damper.level_unit if damper else "A",
        "candidates": candidates,
        "prediction": prediction,
        "screen_fit": screen_fit,
        "screen_names": FITTED,
        "stages": stages,
        "inputs": sorted(json.loads(h5.attrs.get("inputs_json", "{}")).items()),
    }
