"""``vscreen report``: one self-contained HTML page from a campaign store.

Rendered from a Jinja2 template with autoescaping on, so that every string
that comes from a user's files (manifest names, descriptions, warnings) stays
text. Figures are PNGs embedded as data URIs: the file is viewable offline.
"""

from __future__ import annotations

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

from vscreen.identification.boucwen import invariants
from vscreen.identification.params import ModelParams, field_info
from vscreen.identification.screen import DAMPER_NAMES
from vscreen.pipeline.atomic import atomic_path
from vscreen.pipeline.h5store import StoreError, h5_name, open_campaign, vscreen_version
from vscreen.pipeline.paramfile import load_params, params_from_dict
from vscreen.reports.figures import all_figures

__all__ = ["ReportResult", "load_truth", "write_report"]

SCREEN_ROWS = ("k_sx", "k_sz", "c_xs", "c_zs", "c_phi", "f_phi", "f_alpha_m")
INVARIANTS = (
    ("hysteretic_force", "hysteretic_force_n", "N"),
    ("yield_displacement", "yield_displacement_m", "m"),
    ("shape", "shape", "1"),
    ("viscous", "viscous_ns_per_m", "N s/m"),
)


@dataclass(frozen=True)
class ReportResult:
    """What ``vscreen report`` wrote."""

    report: Path
    j_tl: dict[str, float]
    table2: list[dict]
    warnings: dict[str, list[str]]
    figures: tuple[str, ...]

    def to_json(self) -> dict:
        return {
            "report": str(self.report),
            "j_tl": self.j_tl,
            "table2": self.table2,
            "warnings": self.warnings,
            "figures": list(self.figures),
        }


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


def _screen_value(p: ModelParams, key: str) -> float:
    return p.motor.f_alpha_m if key == "f_alpha_m" else getattr(p.screen, key)


def _table1(screen, damper, truth: ModelParams | None) -> list[dict]:
    paper = ModelParams()
    rows = []
    for key in SCREEN_ROWS:
        p = (screen or {}).get("parameters", {}).get(key)
        cls = type(paper.motor) if key == "f_alpha_m" else type(paper.screen)
        unit = field_info(cls, key)["unit"]
        tv = _screen_value(truth, key) if truth else None
        value = p["value"] if p else _screen_value(paper, key)
        rows.append(
            {
                "name": key,
                "unit": unit,
                "value": _fmt(value),
                "stderr": _fmt(p["stderr"], 2) if p else "—",
                "paper": _fmt(_screen_value(paper, key)),
                "truth": _fmt(tv),
                "error": _err(value, tv) if p else "—",
                "source": ("identified" + (", at bound" if p["at_bound"] else ""))
                if p
                else "not identified: Table 1",
            }
        )
    levels = (damper or {}).get("levels", [])
    for k, lv in enumerate(levels):
        bound = "lb" if k == 0 else "ub" if k == len(levels) - 1 and len(levels) > 1 else None
        ref = invariants(getattr(paper.damper, bound)) if bound else {}
        tru = invariants(getattr(truth.damper, bound)) if bound and truth else {}
        for name, inv_key, unit in INVARIANTS:
            p = lv["parameters"].get(name)
            if p is None:
                continue
            rows.append(
                {
                    "name": f"damper {lv['current_a']:g} A: {name}",
                    "unit": unit,
                    "value": _fmt(p["value"]),
                    "stderr": _fmt(p["stderr"], 2),
                    "paper": _fmt(ref.get(inv_key)),
                    "truth": _fmt(tru.get(inv_key)),
                    "error": _err(p["value"], tru.get(inv_key)),
                    "source": "identified"
                    + ("" if p.get("determined", True) else ", undetermined by the data")
                    + (", at bound" if p["at_bound"] else ""),
                }
            )
    if not levels:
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
) -> ReportResult:
    """Render the store's campaign, identification and validation into one HTML file."""
    store, output = Path(store), Path(output)
    if truth is not None and not isinstance(truth, ModelParams):
        truth = load_truth(truth)
    with open_campaign(store) as h5:
        if "validation" not in h5:
            raise StoreError(f"{store}: no validation results; run vscreen validate first")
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
        report=output,
        j_tl=ctx["j_tl"],
        table2=ctx["table2_json"],
        warnings=ctx["warnings"],
        figures=tuple(f.key for f in figures),
    )


def _attr_json(h5: h5py.File, group: str, key: str = "json"):
    return json.loads(h5[group].attrs[key]) if group in h5 else None


def _context(h5: h5py.File, store: Path, truth: ModelParams | None) -> dict:
    screen = _attr_json(h5, "identification/screen")
    damper = _attr_json(h5, "identification/damper")
    val = _attr_json(h5, "validation")
    runs = list(h5.get("screen_runs", {}))
    sensors = sorted({h5_name(s) for r in runs for s in h5[f"screen_runs/{r}/sensors"]})
    warnings = {"ingest": json.loads(h5.attrs.get("warnings_json", "[]"))}
    for name, rec in (("identify damper", damper), ("identify screen", screen), ("validate", val)):
        if rec is not None:
            warnings[name] = list(rec.get("warnings", []))
    semi = h5["validation/semi"]
    by_d = {float(g.attrs["dalpha_rad"]): g.attrs["j_tl"] for g in semi.values()}
    table2 = [
        {
            "label": _pi(r["dalpha_rad"]),
            "jft": [r[d] for d in DAMPER_NAMES],
            "j_tl": float(by_d[min(by_d, key=lambda d, r=r: abs(d - r["dalpha_rad"]))]),
        }
        for r in val["table2"]
    ]
    passive = [
        {"label": {"none": "no dampers"}.get(k, f"dampers at constant {k}"), **v}
        for k, v in val["passive"].items()
    ] + [{"label": f"active, Δα = {_pi(float(k))}", **v} for k, v in val["active"].items()]
    damper_fit = []
    for lv in (damper or {}).get("levels", []):
        for rec, v in lv["nrmse"].items():
            ho = lv.get("holdout_nrmse", {}).get(rec)
            damper_fit.append(
                {
                    "current": f"{lv['current_a']:g}",
                    "record": rec,
                    "nrmse": f"{100 * v:.1f} %",
                    "holdout": f"{100 * ho:.1f} %" if ho is not None else "—",
                    "converged": "yes" if lv["converged"] else "NO",
                }
            )
    screen_fit = [
        {
            "name": r["name"],
            "t_on": r["t_motor_on_s"],
            "t_off": r["t_motor_off_s"],
            "cells": [_fmt(r["values"][k]) for k in SCREEN_ROWS],
            "rms": _fmt(r.get("rms_residual"), 3),
            "converged": "yes" if r["converged"] else "NO",
        }
        for r in (screen or {}).get("runs", [])
    ]
    stages = [
        {
            "name": "ingest",
            "command": h5.attrs.get("command", ""),
            "version": h5.attrs.get("vscreen_version", ""),
        }
    ] + [
        {
            "name": name,
            "command": h5[g].attrs.get("command", ""),
            "version": h5[g].attrs.get("vscreen_version", ""),
        }
        for name, g in (
            ("identify damper", "identification/damper"),
            ("identify screen", "identification/screen"),
            ("validate", "validation"),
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
        "version": vscreen_version(),
        "warnings": warnings,
        "table1": _table1(screen, damper, truth),
        "table2": table2,
        "table2_json": val["table2"],
        "j_tl": val["j_tl"],
        "mse_ft_max": float(h5["validation"].attrs["mse_ft_max"]),
        "dampers": DAMPER_NAMES,
        "passive": passive,
        "damper_fit": damper_fit,
        "screen_fit": screen_fit,
        "screen_names": SCREEN_ROWS,
        "stages": stages,
        "inputs": sorted(json.loads(h5.attrs.get("inputs_json", "{}")).items()),
    }
