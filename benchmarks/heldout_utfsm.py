"""Prediction of a real record the shipped campaign does not hold, per damper class.

The UTFSM authors' repository (DanielMaurelE/vRTHS_AMBC_MRdamper, MIT) also has a
10 mm / 1 Hz test of the same damper, as five preprocessed files (one per
current, no header: time [s], displacement [mm], velocity [mm/s], force [N]).
This script makes them a one-file-per-level campaign (``columns`` names their
columns, ``case`` ties them),
identifies every class on ``sample_data/mts_utfsm`` and applies each with
``vscreen predict``: the NRMSE per current of a stroke and frequency no fit saw.

It also predicts the shipped ``sample_data/mts_utfsm_heldout`` (excerpts of the
authors' 9-12 Hz validation logs, of a 25 mm / 0.25 Hz test and of their 5 mm /
4 Hz logger export), which needs no download.

Usage: python benchmarks/heldout_utfsm.py [--preprocessed DIR] [--case 10mm1Hz]
(default DIR: ../shared/data/mts_utfsm/preprocessed beside the repository; the
10 mm / 1 Hz part is skipped when its files are not there)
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
        tests = {"sample_data/mts_utfsm_heldout": ROOT / "sample_data" / "mts_utfsm_heldout"}
        if (args.preprocessed / f"{args.case}0A.txt").is_file():
            (tmp / args.case).mkdir()
            write_campaign(args.preprocessed, args.case, tmp / args.case)
            tests[f"{args.case} ({args.preprocessed})"] = tmp / args.case
        for k, root in enumerate(tests.values()):
            run_ingest(root, tmp / f"test{k}.h5")
        run_ingest(ROOT / "sample_data" / "mts_utfsm", tmp / "train.h5")
        for kind in MODEL_CLASSES:
            train = tmp / f"train_{kind}.h5"
            shutil.copy(tmp / "train.h5", train)
            identify_damper(train, model=kind)
            print(f"{kind}, fitted to sample_data/mts_utfsm: NRMSE (agreement floor)")
            for k, label in enumerate(tests):
                test = tmp / f"test{k}_{kind}.h5"
                shutil.copy(tmp / f"test{k}.h5", test)
                res = predict_damper(train, test)
                cells = "  ".join(
                    f"{r.name} {r.level:g} {r.level_unit} {100 * r.nrmse:.1f} % "
                    f"({100 * (r.agreement_floor or float('nan')):.1f})"
                    for r in res.records
                )
                print(f"  {label}: {cells}", flush=True)


if __name__ == "__main__":
    main()
