"""End-to-end timings of a new user's first run and of warm runs, against the goals.

Measures, on this machine, each as the median of ``--repeat`` runs:
  * cold ``vscreen simulate`` (empty ``NUMBA_CACHE_DIR``: every kernel compiled) and warm,
  * the simulator in-process, warm: the paper's passive 28-s scenario and the
    semi-active 6-s one (``benchmarks/simulate.py`` has their accuracy),
  * ``vscreen run sample_data/twin``, cold and warm, per stage (the ``--json``
    record's ``stage_seconds``), and its peak memory (proportional set size of the
    whole process tree, worker processes included, sampled every 50 ms),
  * with ``--install``: the README's first command on a fresh clone and virtual
    environment (clone, ``python3 -m venv``, ``pip install -e .``, ``vscreen run``),
    install and every compilation included. pip's download cache is whatever
    this machine has; say so when quoting it.

Usage: python benchmarks/e2e.py [--repeat N] [--install] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VSCREEN = Path(sys.executable).with_name("vscreen")

GOALS = {  # name: (goal, unit), issue 13
    "README command 1, fresh clone and venv": (120.0, "s"),
    "vscreen run, cold (install excluded)": (None, "s"),
    "vscreen run, warm": (40.0, "s"),
    "  identify screen, warm": (20.0, "s"),
    "vscreen simulate, cold": (15.0, "s"),
    "vscreen simulate, warm": (None, "s"),
    "passive 28-s scenario, in-process": (0.040, "s"),
    "semi-active 6-s scenario, in-process": (0.080, "s"),
    "vscreen run, peak memory": (1000.0, "MB"),
}


def _pss_kb(pid: int) -> int | None:
    """Proportional set size [kB]: shared pages (a forked worker's) counted once."""
    try:
        with open(f"/proc/{pid}/smaps_rollup") as f:
            for line in f:
                if line.startswith("Pss:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def _tree_rss_mb(pid: int) -> float:
    """Memory of a process and all its descendants [MB] (Linux /proc): the sum of
    their proportional set sizes, or of their resident sets where that is missing
    (which counts the pages forked workers share with their parent twice)."""
    children: dict[int, list[int]] = {}
    rss: dict[int, int] = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        p = int(entry.name)
        children.setdefault(int(fields[1]), []).append(p)
        rss[p] = int(fields[21])  # pages
    total, todo = 0.0, [pid]
    page_kb = os.sysconf("SC_PAGE_SIZE") / 1024
    while todo:
        p = todo.pop()
        pss = _pss_kb(p)
        total += pss if pss is not None else rss.get(p, 0) * page_kb
        todo.extend(children.get(p, ()))
    return total * 1024 / 1e6


def _timed(cmd: list[str], env: dict | None = None, cwd: Path = ROOT) -> tuple[float, float, str]:
    """Run a command; returns (wall seconds, peak tree memory [MB], stdout)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    peak = [0.0]
    done = threading.Event()

    def watch():
        while not done.is_set():
            if sys.platform.startswith("linux"):
                peak[0] = max(peak[0], _tree_rss_mb(proc.pid))
            done.wait(0.05)

    th = threading.Thread(target=watch, daemon=True)
    th.start()
    out, err = proc.communicate()
    seconds = time.perf_counter() - t0
    done.set()
    th.join()
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{err[-2000:]}")
    return seconds, peak[0], out


def _env(cache: Path | None) -> dict:
    env = dict(os.environ)
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = str(cache)
    return env


def _in_process(repeat: int) -> dict[str, float]:
    from vscreen.model.params import ModelParams
    from vscreen.model.simulator import Scenario, simulate

    out = {}
    for name, sc in (
        ("passive 28-s scenario, in-process", Scenario()),
        (
            "semi-active 6-s scenario, in-process",
            Scenario(control="semi", dalpha=-0.75 * math.pi, t_nominal=2.0),
        ),
    ):
        simulate(ModelParams(), sc)
        ts = []
        for _ in range(max(repeat, 5)):
            t0 = time.perf_counter()
            simulate(ModelParams(), sc)
            ts.append(time.perf_counter() - t0)
        out[name] = statistics.median(ts)
    return out


def _runs(repeat: int, tmp: Path) -> tuple[dict[str, list[float]], list[float]]:
    times: dict[str, list[float]] = {}
    peaks = []
    warm_cache = tmp / "numba-warm"
    sim = [str(VSCREEN), "simulate", "--json"]
    run = [str(VSCREEN), "run", "sample_data/twin", "--json"]
    for k in range(repeat):
        cold = tmp / f"numba-cold-{k}"
        s, _, _ = _timed(sim, _env(cold))
        times.setdefault("vscreen simulate, cold", []).append(s)
        cold = tmp / f"numba-cold-run-{k}"
        s, _, out = _timed([*run, "--out", str(tmp / f"cold{k}")], _env(cold))
        times.setdefault("vscreen run, cold (install excluded)", []).append(s)
    _timed(sim, _env(warm_cache))
    _timed([*run, "--out", str(tmp / "prime")], _env(warm_cache))
    for k in range(repeat):
        s, _, _ = _timed(sim, _env(warm_cache))
        times.setdefault("vscreen simulate, warm", []).append(s)
        s, peak, out = _timed([*run, "--out", str(tmp / f"warm{k}")], _env(warm_cache))
        times.setdefault("vscreen run, warm", []).append(s)
        peaks.append(peak)
        for stage, sec in json.loads(out)["stage_seconds"].items():
            times.setdefault(f"  {stage.replace('_', ' ')}, warm", []).append(sec)
    return times, peaks


def _install(tmp: Path) -> float:
    """The README's first command on a fresh clone, timed as a whole."""
    clone = tmp / "clone"
    t0 = time.perf_counter()
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    cmd = (
        "python3 -m venv .venv && .venv/bin/pip install -q -e . && "
        ".venv/bin/vscreen run sample_data/twin --out out"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "VIRTUAL_ENV")}
    subprocess.run(cmd, shell=True, cwd=clone, env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--install", action="store_true", help="also time README command 1")
    ap.add_argument("--json", type=Path, help="write the results here")
    args = ap.parse_args()
    results: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="vscreen-e2e-") as d:
        tmp = Path(d)
        if args.install:
            results["README command 1, fresh clone and venv"] = _install(tmp)
        times, peaks = _runs(args.repeat, tmp)
        results.update({k: statistics.median(v) for k, v in times.items()})
        results["vscreen run, peak memory"] = statistics.median(peaks)
        shutil.rmtree(tmp, ignore_errors=True)
    results.update(_in_process(args.repeat))
    print(f"{os.cpu_count()} cores, Python {sys.version.split()[0]}, medians of {args.repeat}")
    print(f"{'':44s} {'measured':>10s} {'goal':>10s}")
    order = [k for k in GOALS if k in results] + sorted(k for k in results if k not in GOALS)
    for name in order:
        goal, unit = GOALS.get(name, (None, "s"))
        v = results[name]
        shown = f"{v * 1e3:.0f} ms" if unit == "s" and v < 1.0 else f"{v:.1f} {unit}"
        g = "" if goal is None else (f"{goal * 1e3:.0f} ms" if goal < 1 else f"{goal:g} {unit}")
        mark = "" if goal is None else ("  ok" if v <= goal else "  over")
        print(f"{name:44s} {shown:>10s} {g:>10s}{mark}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
