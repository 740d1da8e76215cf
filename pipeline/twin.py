"""A digital twin of the paper's measurement campaign, written as raw files.

``vscreen twin OUT_DIR`` simulates the screen (Table 1 or ``--params``) and the
Bouc-Wen damper, passes the results through models of the sensors and the
data logger, and writes exactly what ``vscreen ingest`` reads: a
``campaign.toml`` manifest, logger CSV files (gzip) of accelerometer volts for
the screen runs, and MTS-style text exports of the damper tests. What the
pipeline must not see — the parameters and the sensors' true calibration, the
simulated truth signals — goes to ``truth/`` (``truth.toml``, ``truth.h5``).

Sensor model (ADXL325/326 datasheets, Sec. 3.2): ratiometric sensitivity and
zero-g level with part-to-part spread, white noise at the datasheet noise
density, gravity and the riddle's specific force projected on the sensor's X/Y
axes mounted on the side wall at about 18 deg, a few impulsive spikes from
material, the evaluation board's first-order 50 Hz anti-aliasing filter (applied
to the 4 kHz simulation before sampling), output rails, then the logger's ADC
quantisation at the parameters' ``fs`` (Table 1's 1 kHz; another rate simulated at
the first multiple of it from 4 kHz on). The damper tests are sampled at 1 kHz, an
instrument of their own. Same seed, same bytes (fixed clock, gzip mtime 0).
"""

from __future__ import annotations

import dataclasses as dc
import gzip
import io
import math
import sys
from dataclasses import dataclass
from datetime import datetime, timedelta
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

import numpy as np
import tomli_w
from scipy.signal import butter, lfilter, lfilter_zi

from vscreen.identification.screen_fit import at_sensors
from vscreen.model.boucwen import bw_response
from vscreen.model.kinematics import point_position
from vscreen.model.params import MACHINE_KEYS, ModelParams, ParameterError, get_dotted
from vscreen.model.sensors import G0, SENSOR_MODELS
from vscreen.model.simulator import Scenario, simulate
from vscreen.pipeline.atomic import atomic_path, atomic_write_text
from vscreen.pipeline.h5store import write_dataset, write_store

__all__ = ["SensorPlacement", "TwinResult", "load_layout", "write_twin"]


@dataclass(frozen=True)
class SensorPlacement:
    """Where the twin bolts an accelerometer to the riddle."""

    id: str
    model: str
    """ADXL325 or ADXL326."""
    position_m: tuple[float, float]
    """(l, h) on the riddle [m]."""
    mount_angle_deg: float
    """Declared angle of the X axis from the riddle's l axis [deg]; the true one
    differs by a drawn 0.3 deg (rms)."""


# Sensor positions (l, h) [m] of Sec. 3.2, mounted on the side wall at 18 deg;
# the extreme ones are the +-16 g parts.
TWIN_SENSORS = (
    SensorPlacement("S1", "ADXL326", (-0.501, 0.304), 18.0),
    SensorPlacement("S2", "ADXL325", (-0.191, 0.185), 18.0),
    SensorPlacement("S3", "ADXL325", (0.339, 0.015), 18.0),
    SensorPlacement("S4", "ADXL326", (0.559, -0.035), 18.0),
)
SUPPLY_V = 3.0
ADC_RANGE = (0.0, 3.3)
ADC_BITS = 16
FS_SIM = 4000.0
"""The twin simulates at this rate or the next multiple of its logger's [Hz]."""
MIN_LOG_HZ = 200.0
"""The lowest logger rate the twin writes [Hz]: four times the sensor boards' 50 Hz
anti-aliasing filter, whose first order leaves more above the Nyquist frequency."""
# (name, rest [s], nominal [s], motor times in the manifest?)
TWIN_RUNS = (("run1", 0.5, 20.0, True), ("run2", 0.6, 20.0, True), ("run3", 0.7, 20.0, False))
MTS_CASES = ((1.5, 15.0), (6.0, 5.0), (20.0, 2.0))  # (Hz, mm), Sec. 3.6


@dataclass(frozen=True)
class TwinResult:
    out_dir: Path
    files: tuple[Path, ...]
    seed: int

    def to_json(self) -> dict:
        return {
            "out_dir": str(self.out_dir),
            "seed": self.seed,
            "files": [str(p.relative_to(self.out_dir)) for p in self.files],
        }


def _gzip_bytes(text: str) -> bytes:
    buf = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buf, mtime=0) as gz:
        gz.write(text.encode())
    return buf.getvalue()


def _logger_csv(volts: np.ndarray, fs: float, start: datetime) -> str:
    n = volts.shape[1]
    lines = [
        "Header Size:  7",
        "Version:  2",
        f"Sampling Interval:  {1 / fs:g}",
        f"Sampling Rate:  {fs:g}",
        f"Sample Count:  {n}",
        "Device Serial Number:  0",
        "Sample Number, Date/Time, "
        + ", ".join(f"CHANNEL{k}" for k in range(volts.shape[0]))
        + ", Events",
    ]
    fmt = " ".join(["{:.4f},"] * volts.shape[0])
    for i in range(n):
        stamp = (start + timedelta(seconds=i / fs)).strftime("%m/%d/%Y %I:%M:%S.%f")[:-3]
        ampm = "PM" if (start + timedelta(seconds=i / fs)).hour >= 12 else "AM"
        row = fmt.format(*volts[:, i]).rstrip(",")
        event = ", DAQ Start" if i == 0 else (", DAQ Stop" if i == n - 1 else "")
        lines.append(f"{i + 1:>10},   {stamp} {ampm}, {row}{event}")
    return "\n".join(lines) + "\n"


def _sensor_volts(res, l, h, mount, sens, v0x, v0y, noise_v, rng, n_spikes):
    """Sensor X/Y output [V] at the simulation's rate before the anti-aliasing filter."""
    ax, az = res.point_acceleration(l, h)
    fx, fz = ax, az + res.params.screen.g  # specific force: gravity counts
    ang = mount - res.X[:, 2]  # the sensor turns with the riddle
    c, s = np.cos(ang), np.sin(ang)
    f_x = fx * c + fz * s
    f_y = -fx * s + fz * c
    vx = v0x + sens * f_x / G0 + rng.normal(0, noise_v, f_x.size)
    vy = v0y + sens * f_y / G0 + rng.normal(0, noise_v, f_y.size)
    fs = res.params.fs
    t = np.arange(vx.size) / fs
    for _ in range(n_spikes):  # material hitting the deck: a 400-Hz structural ring-down
        k = int(rng.integers(int(0.2 * vx.size), int(0.9 * vx.size)))
        target = vx if rng.random() < 0.5 else vy
        tau = t[k : k + int(0.01 * fs)] - t[k]
        target[k : k + tau.size] += (
            rng.uniform(15, 30) * sens * np.sin(2 * math.pi * 400 * tau) * np.exp(-tau / 1.5e-3)
        )
    return vx, vy


def logger_rates(params: ModelParams) -> tuple[float, float]:
    """The twin's logger rate, the parameters' ``fs`` [Hz], and its simulation's: the
    first multiple of it at or above :data:`FS_SIM` [Hz] (one RK4 step per sample)."""
    fs = float(params.fs)
    if fs < MIN_LOG_HZ:
        raise ParameterError(
            f"fs: the twin's logger samples at the parameters' fs, at least {MIN_LOG_HZ:g} Hz "
            f"(four times the sensor boards' 50 Hz filter), got {fs:g}"
        )
    return fs, fs * max(1, math.ceil(FS_SIM / fs - 1e-9))


def _screen_run(params, t_rest, t_nominal, sensors, rng, rates: tuple[float, float]):
    fs_log, fs_sim = rates  # logger_rates(params)
    p = dc.replace(params, fs=fs_sim, numerics=dc.replace(params.numerics, substeps=1.0))
    res = simulate(p, Scenario(t_rest=t_rest, t_nominal=t_nominal))
    b, a = butter(1, 50.0, fs=fs_sim)  # evaluation board RC filter, bilinear transform
    lsb = (ADC_RANGE[1] - ADC_RANGE[0]) / 2**ADC_BITS
    chans = []
    for s in sensors:
        vx, vy = _sensor_volts(
            res,
            *s["position_m"],
            math.radians(s["mount_deg"]),
            s["sensitivity_v_per_g"],
            s["zero_g_x_v"],
            s["zero_g_y_v"],
            s["noise_v"],
            rng,
            2,
        )
        for v in (vx, vy):
            v = lfilter(b, a, v, zi=lfilter_zi(b, a) * v[0])[0]  # starts settled at rest
            v = np.clip(v, 0.05, s["supply_v"] - 0.05)  # output rails
            v = v[:: int(round(fs_sim / fs_log))]
            v = np.clip(np.round((v - ADC_RANGE[0]) / lsb) * lsb + ADC_RANGE[0], *ADC_RANGE)
            chans.append(v)
    step = int(round(fs_sim / fs_log))
    truth = {"t": res.t[::step], "t_on": res.t_on, "t_off": res.t_off, "t_stop": res.t_stop}
    la, ha = params.l_a, params.h_a
    xa, za = point_position(la, ha, res.X[:, 0], res.X[:, 1], res.X[:, 2])
    truth["x_a"] = (xa - la)[::step]
    truth["z_a"] = (za - ha)[::step]
    truth["phi_s"] = res.X[::step, 2]
    truth["exciter_hz"] = res.exciter_speed[::step] / (2 * math.pi)
    return np.vstack(chans), truth


def _mts_record(bw_lb, bw_ub, f, amp_mm, rng):
    """One MTS text export: 0 A then 1 A, ramps, a pause, noise and a static offset."""
    fs_fine, fs = 10000.0, 1000.0
    n_cyc = max(5, int(round(4 * f)))
    t_move = n_cyc / f
    rest, pause = 0.5, 1.0
    seg = rest + t_move + rest
    total = 2 * seg + pause
    t = np.arange(int(round(total * fs_fine))) / fs_fine
    x = np.zeros_like(t)
    v = np.zeros_like(t)
    cur = np.zeros_like(t)
    w = 2 * math.pi * f
    a = 1e-3 * amp_mm
    for t0 in (rest, seg + pause + rest):
        m = (t >= t0) & (t < t0 + t_move)
        tau = t[m] - t0
        env = np.clip(np.minimum(tau, t_move - tau) * f, 0, 1)  # one-cycle ramps
        env = 0.5 - 0.5 * np.cos(math.pi * env)
        x[m] = a * env * np.sin(w * tau)
        v[m] = np.gradient(x[m], 1 / fs_fine)
    cur[t >= seg + 0.5 * pause] = 1.0
    force = np.empty_like(t)
    for level, bw in ((0.0, bw_lb), (1.0, bw_ub)):
        m = cur == level
        force[m], _ = bw_response(bw, x[m], v[m], 1 / fs_fine)
    step = int(fs_fine / fs)
    t, x, force, cur = t[::step], x[::step], force[::step], cur[::step]
    x_meas = 0.0123 + x + rng.normal(0, 1e-6, x.size)  # LVDT: static offset, noise
    f_meas = force + rng.normal(0, 3.0, x.size)  # load cell noise [N]
    i_meas = cur + rng.normal(0, 0.003, x.size)
    lines = [
        "MTS TestSuite text export (vscreen digital twin)",
        f"Test: sinusoid {f:g} Hz, {amp_mm:g} mm; currents 0 A then 1 A",
        "Time (s)\tDisplacement (mm)\tForce (kN)\tCurrent (A)",
    ]
    lines += [
        f"{a_:.4f}\t{1e3 * b_:.5f}\t{1e-3 * c_:.6f}\t{d_:.4f}"
        for a_, b_, c_, d_ in zip(t, x_meas, f_meas, i_meas, strict=True)
    ]
    truth = {"t": t, "displacement": x, "force": force, "current": cur}
    return "\n".join(lines) + "\n", truth


def _g(x: float) -> float:
    """A float as the manifest shows it: six significant digits."""
    return float(f"{x:g}")


def _machine(params: ModelParams) -> dict:
    """The twin's machine description: every :data:`MACHINE_KEYS` value, as drawn."""
    doc: dict = {}
    for key in MACHINE_KEYS:
        *tables, name = key.split(".")
        t = doc
        for part in tables:
            t = t.setdefault(part, {})
        t[name] = float(get_dotted(params, key))
    return doc


def _which(params: ModelParams) -> str:
    """Whose screen the twin is, for its campaign's description."""
    table1 = ModelParams()
    if (params.screen, params.motor, params.damper) == (table1.screen, table1.motor, table1.damper):
        return "Table 1"
    return "a screen unlike Table 1's: its machine below, its truth in truth/"


def _manifest(sensors, runs, params: ModelParams) -> str:
    doc = {
        "campaign": {
            "name": "twin",
            "description": f"Simulated screen runs ({_which(params)}) and MTS damper tests",
        },
        # what a user knows of the machine: its masses, geometry and nameplate
        "machine": _machine(params),
        "logger": {
            "sample_rate_hz": params.fs,
            "adc_range_v": list(ADC_RANGE),
            "adc_bits": ADC_BITS,
        },
        "accelerometer": [
            {
                "id": s["id"],
                "model": s["model"],
                "supply_v": SUPPLY_V,
                "calibration": "nominal",
                "position_m": [float(v) for v in s["position_m"]],
                "mount_angle_deg": s["declared_mount_deg"],
                "channel_x": f"CHANNEL{2 * k}",
                "channel_y": f"CHANNEL{2 * k + 1}",
            }
            for k, s in enumerate(sensors)
        ],
        "screen_run": [
            {
                "name": name,
                "file": f"screen/{name}.csv.gz",
                "format": "logger_csv",
                "rest_s": [0.0, _g(t_rest - 0.1)],
                **({"motor_on_s": _g(t_on), "motor_off_s": _g(t_off)} if known else {}),
            }
            for name, t_rest, _t_nom, known, t_on, t_off in runs
        ],
        "damper_test": [
            {
                "name": (tag := f"{amp:g}mm_{f:g}Hz".replace(".", "p")),
                "file": f"damper/{tag}.txt",
                "format": "mts_text",
                "force_channel": "Force",
                "displacement_channel": "Displacement",
                "amplitude_mm": float(amp),
                "frequency_hz": float(f),
                "segmentation": "current_channel",
                "current_channel": "Current",
                "currents_a": [0.0, 1.0],
            }
            for f, amp in MTS_CASES
        ],
    }
    head = (
        "# vscreen digital twin of the paper's campaign (vscreen twin). The true sensor\n"
        "# calibration and model parameters are in truth/, which ingest never reads.\n\n"
    )
    return head + tomli_w.dumps(doc)


def _truth_toml(seed: int, sensors, runs, params: ModelParams) -> str:
    doc = {
        "sensors": {
            s["id"]: {
                "model": s["model"],
                "sensitivity_v_per_g": s["sensitivity_v_per_g"],
                "zero_g_x_v": s["zero_g_x_v"],
                "zero_g_y_v": s["zero_g_y_v"],
                "mount_angle_deg": s["mount_deg"],
                "noise_v_rms": s["noise_v"],
            }
            for s in sensors
        },
        "runs": {
            name: {"motor_on_s": t_on, "motor_off_s": t_off, "times_in_manifest": known}
            for name, _t_rest, _t_nom, known, t_on, t_off in runs
        },
        "model": dc.asdict(params),
    }
    head = f"# truth of the vscreen twin, seed {seed}; ingest never reads this file\n\n"
    return head + tomli_w.dumps(doc)


def load_layout(path: str | Path) -> tuple[SensorPlacement, ...]:
    """Read a sensor layout for the twin: ``[[accelerometer]]`` tables with ``id``,
    ``model``, ``position_m = [l, h]`` and ``mount_angle_deg``, as in a manifest
    (the channels are the twin's). Checked as a manifest's accelerometers are."""
    from vscreen.pipeline.manifest import ManifestError, accelerometer_table

    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ManifestError(f"{path}: cannot read the sensor layout ({exc})") from None
    unknown = sorted(set(doc) - {"accelerometer"})
    tables = doc.get("accelerometer")
    if unknown or not isinstance(tables, list) or not tables:
        raise ManifestError(
            f"{path}: a sensor layout is one or more [[accelerometer]] tables"
            + (f" (unknown: {', '.join(unknown)})" if unknown else "")
        )
    out = []
    for k, t in enumerate(tables):
        allowed = {"id", "model", "position_m", "mount_angle_deg"}
        extra = sorted(set(t) - allowed) if isinstance(t, dict) else []
        if not isinstance(t, dict) or extra:
            raise ManifestError(
                f"{path}: accelerometer[{k}]: a layout gives only {', '.join(sorted(allowed))}"
            )
        a = accelerometer_table(t | {"channel_x": "X", "channel_y": "Y"}, k, f"{path}: ")
        out.append(SensorPlacement(a.id, a.model, a.position_m, a.mount_angle_deg))
    if len({s.id for s in out}) < len(out):
        raise ManifestError(f"{path}: two accelerometers have the same id")
    if len(out) < 2:
        raise ManifestError(f"{path}: the screen fit needs at least two accelerometers")
    return tuple(out)


def write_twin(
    out_dir: str | Path,
    seed: int = 0,
    params: ModelParams | None = None,
    progress=None,
    layout: tuple[SensorPlacement, ...] = TWIN_SENSORS,
) -> TwinResult:
    """Write the twin campaign to ``out_dir`` (created; existing files replaced atomically).

    ``layout``: the accelerometers' placement (Sec. 3.2's by default).
    """
    params = params or ModelParams()
    if layout != TWIN_SENSORS:  # the averaged location is this layout's (Table 1's is Sec. 3.2's)
        params = at_sensors(params, [p.position_m for p in layout])
    out = Path(out_dir)
    fs_log, fs_sim = logger_rates(params)
    rng = np.random.default_rng(seed)
    sensors = []
    for place in layout:
        m = SENSOR_MODELS[place.model]
        sens = m.sensitivity_at(SUPPLY_V) * (1 + rng.normal(0, 0.03))
        sensors.append(
            {
                "id": place.id,
                "model": place.model,
                "position_m": place.position_m,
                "supply_v": SUPPLY_V,
                "sensitivity_v_per_g": sens,
                "zero_g_x_v": SUPPLY_V / 2 + rng.normal(0, 0.04),
                "zero_g_y_v": SUPPLY_V / 2 + rng.normal(0, 0.04),
                "declared_mount_deg": place.mount_angle_deg,
                "mount_deg": place.mount_angle_deg + rng.normal(0, 0.3),
                "noise_v": m.noise_ug_per_rthz * 1e-6 * math.sqrt(fs_sim / 2) * sens,
            }
        )
    files: list[Path] = []
    truth_runs = {}
    run_rows = []
    start = datetime(2026, 1, 12, 10, 0, 0)
    steps = len(TWIN_RUNS) + len(MTS_CASES)
    if progress:
        progress(0, steps)
    for k, (name, t_rest, t_nom, known) in enumerate(TWIN_RUNS):
        volts, truth = _screen_run(params, t_rest, t_nom, sensors, rng, (fs_log, fs_sim))
        path = out / "screen" / f"{name}.csv.gz"
        with atomic_path(path) as tmp:
            tmp.write_bytes(_gzip_bytes(_logger_csv(volts, fs_log, start + timedelta(hours=k))))
        files.append(path)
        truth_runs[name] = truth
        run_rows.append((name, t_rest, t_nom, known, truth["t_on"], truth["t_off"]))
        if progress:
            progress(k + 1, steps)
    truth_mts = {}
    for k, (f, amp) in enumerate(MTS_CASES):
        text, truth = _mts_record(params.damper.lb, params.damper.ub, f, amp, rng)
        tag = f"{amp:g}mm_{f:g}Hz".replace(".", "p")
        path = out / "damper" / f"{tag}.txt"
        atomic_write_text(path, text)
        files.append(path)
        truth_mts[tag] = truth
        if progress:
            progress(len(TWIN_RUNS) + k + 1, steps)
    manifest = out / "campaign.toml"
    atomic_write_text(manifest, _manifest(sensors, run_rows, params))
    files.append(manifest)
    # Truth: what the pipeline must recover, never read by it.
    truth_toml = out / "truth" / "truth.toml"
    atomic_write_text(truth_toml, _truth_toml(seed, sensors, run_rows, params))
    truth_h5 = out / "truth" / "truth.h5"
    with write_store(truth_h5, track_order=True) as h5:
        h5.attrs["seed"] = seed
        for name, tr in truth_runs.items():
            g = h5.create_group(f"screen_runs/{name}")
            for key in ("t", "x_a", "z_a", "phi_s", "exciter_hz"):
                unit = {"t": "s", "x_a": "m", "z_a": "m", "phi_s": "rad", "exciter_hz": "Hz"}[key]
                write_dataset(g, key, tr[key], unit, f"simulated truth: {key}")
            for key in ("t_on", "t_off", "t_stop"):
                g.attrs[key + "_s"] = math.nan if tr[key] is None else tr[key]
        for tag, tr in truth_mts.items():
            g = h5.create_group(f"damper_tests/{tag}")
            for key, unit in (("t", "s"), ("displacement", "m"), ("force", "N"), ("current", "A")):
                write_dataset(g, key, tr[key], unit, f"noise-free truth: {key}")
    files += [truth_toml, truth_h5]
    return TwinResult(out_dir=out, files=tuple(files), seed=seed)
