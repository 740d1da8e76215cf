"""Prediction of a real record the shipped campaign does not hold, per damper class.

The UTFSM authors' repository (DanielMaurelE/vRTHS_AMBC_MRdamper, MIT) also has a
10 mm / 1 Hz test of the same damper, as five preprocessed files (one per
current, no header: time [s], displacement [mm], velocity [mm/s], force [N]).
This script makes them a one-file-per-level campaign (``columns`` names their
columns, ``case`` ties them),
identifies every class on ``sample_data/mts_utfsm`` and applies each with
``vscreen predict``: the NRMSE per current of a stroke and frequency no fit saw.

Usage: python benchmarks/heldout_utfsm.py [--preprocessed DIR] [--case 10mm1Hz]
(default DIR: ../shared/data/mts_utfsm/preprocessed beside the repository)
"""

from __future__ import annotations

import argparse
import re
import shutil
import tempfile
from pathlib import Path

from vscreen.model.dampers import MODEL_CLASSES
from vscreen.pipeline.identify import identify_damper
from vscreen.pipeline.ingest import run_ingest
from vscreen.pipeline.predict import predict_damper

ROOT = Path(__file__).resolve().parents[1]
TAGS = {"0A": 0.0, "0x25A": 0.25, "0x5A": 0.5, "0x75A": 0.75, "1A": 1.0}


def write_campaign(src: Path, case: str, dst: Path) -> None:
    """The authors' files of ``case`` (e.g. ``10mm1Hz``), copied as they are, and a
    manifest that names their columns (they have no header line)."""
    m = re.fullmatch(r"(\d+)mm(\d+)Hz", case)
    if not m:
        raise SystemExit(f"--case {case!r}: expected e.g. 10mm1Hz")
    amp, freq = m.groups()
    text = [f'[campaign]\nname = "utfsm-{case}"\n']
    for tag, level in TAGS.items():
        name = f"{case}{tag}.txt"
        shutil.copy(src / name, dst / name)
        text.append(
            f'[[damper_test]]\nname = "{case}_{tag}"\ncase = "{case}"\nfile = "{name}"\n'
            'columns = ["time (s)", "displacement (mm)", "velocity (mm/s)", "force (N)"]\n'
            'force_channel = "force"\ndisplacement_channel = "displacement"\n'
            "force_sign = -1\n"  # as the logger files: the load cell reads the resistance
            f'amplitude_mm = {amp}\nfrequency_hz = {freq}\nsegmentation = "file"\n'
            f"currents_a = [{level}]\n"
        )
    (dst / "campaign.toml").write_text("\n".join(text))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--preprocessed",
        type=Path,
        default=ROOT.parent / "shared" / "data" / "mts_utfsm" / "preprocessed",
    )
    ap.add_argument("--case", default="10mm1Hz")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "test").mkdir()
        write_campaign(args.preprocessed, args.case, tmp / "test")
        run_ingest(tmp / "test", tmp / "test.h5")
        run_ingest(ROOT / "sample_data" / "mts_utfsm", tmp / "train.h5")
        print(f"{args.case}, predicted from sample_data/mts_utfsm (NRMSE per current)")
        for kind in MODEL_CLASSES:
            train, test = tmp / f"train_{kind}.h5", tmp / f"test_{kind}.h5"
            shutil.copy(tmp / "train.h5", train)
            shutil.copy(tmp / "test.h5", test)
            identify_damper(train, model=kind)
            res = predict_damper(train, test)
            cells = "  ".join(f"{r.current_a:g} A {100 * r.nrmse:5.1f} %" for r in res.records)
            print(f"  {kind:<9} {cells}   worst {100 * res.worst_nrmse:.1f} %", flush=True)


if __name__ == "__main__":
    main()
