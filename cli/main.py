"""The ``vscreen`` command line (Typer). Each command parses options and calls one function."""

from __future__ import annotations

import contextlib
import functools
import json
import math
import re
import shlex
import sys
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from vscreen.model.errors import VscreenError
from vscreen.model.modes import CONTROL_MODES, PASSIVE_MODES, SCENARIO_KINDS

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    # plain help: rich markup would eat the units in square brackets ("[s]")
    rich_markup_mode=None,
    help="vscreen: vibrating screen with MR dampers, simulation, identification, reports.",
)


def _print_version(asked: bool) -> None:
    """vscreen's version and source digest, and what it runs on: for a bug report."""
    if not asked:
        return
    import platform
    from importlib.metadata import PackageNotFoundError, version

    from vscreen.pipeline.h5store import build_label, code_digest, vscreen_version

    def of(name: str) -> str:
        try:
            return f"{name} {version(name)}"
        except PackageNotFoundError:
            return f"{name} (not installed)"

    typer.echo(f"vscreen {build_label(vscreen_version(), code_digest())}")
    libraries = ("numpy", "scipy", "numba", "pandas", "h5py", "control", "matplotlib", "typer")
    typer.echo(f"Python {platform.python_version()}; " + ", ".join(map(of, libraries)))
    raise typer.Exit()


@app.callback()
def _main(
    show_version: Annotated[
        bool,
        typer.Option(
            "--version",
            help="Print vscreen's version and source digest, and what it runs on; then exit.",
            callback=_print_version,
            is_eager=True,
        ),
    ] = False,
) -> None:
    # before matplotlib or numba look for their caches: a container's user may
    # have no writable home, where each would complain or fail on every run
    from vscreen.model.host import caches_beside_an_unwritable_home

    caches_beside_an_unwritable_home()


class OptionError(VscreenError, ValueError):
    """A command-line option's value cannot be read; the message names the option."""


# The choices come from the model's own lists, so --help and the checks cannot drift.
Control = Enum("Control", [(m, m) for m in CONTROL_MODES], type=str)
PassiveControl = Enum("PassiveControl", [(m, m) for m in PASSIVE_MODES], type=str)
ScenarioKind = Enum("ScenarioKind", [(k, k) for k in SCENARIO_KINDS], type=str)


class Target(str, Enum):
    """What ``vscreen identify`` fits."""

    damper = "damper"
    screen = "screen"


_ANGLE = re.compile(r"^([+-]?)(\d*\.?\d*(?:e[+-]?\d+)?)?(?:/(\d*\.?\d+))?\*?pi(?:/(\d*\.?\d+))?$")


def parse_angle(text: str) -> float:
    """Radians from '0.785', '-0.75pi', '-3/4pi', 'pi/4', '1/4*pi' or '45deg'.

    Raises
    ------
    ValueError
        For anything else, with the accepted forms in the message.
    """
    s = text.strip().lower().replace(" ", "").replace("π", "pi")
    value = math.nan
    try:
        if s.endswith("deg"):
            value = math.radians(float(s[:-3]))
        elif "pi" not in s:
            value = float(s)
        elif m := _ANGLE.match(s):
            sign, num, den1, den2 = m.groups()
            coef = float(num) if num not in (None, "", ".") else 1.0
            value = coef * math.pi / float(den1 or 1) / float(den2 or 1)
            value = -value if sign == "-" else value
    except (ValueError, ZeroDivisionError):
        pass
    if math.isfinite(value):
        return value
    raise OptionError(
        f"--dalpha: cannot read {text!r} as an angle; use radians (-2.356), "
        "multiples of pi (-0.75pi, -3/4pi, pi/4) or degrees (45deg)"
    )


def _clean(obj):
    """JSON-safe copy: NaN and infinities become null, paths become strings."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _emit_json(record: dict) -> None:
    sys.stdout.write(json.dumps(_clean(record), allow_nan=False) + "\n")


def _model(params: Path | None):
    """The parameter file's model, Table 1 for anything it omits (Table 1 without one)."""
    from vscreen.model.params import ModelParams
    from vscreen.pipeline.paramfile import load_params

    return load_params(params) if params else ModelParams()


def _base(params: Path | None):
    """For the stages: the parameter file's model, or None to use the store's [machine]."""
    return _model(params) if params else None


def _interrupt(exc: BaseException | None) -> KeyboardInterrupt | None:
    """The interrupt that ``exc`` is, or that caused it; else ``None``."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def user_errors(func):
    """Turn the errors a user can fix into one line on stderr and exit code 2.

    Those are the project's own error types (:class:`VscreenError`: parameter,
    manifest, raw-format and store errors) and the operating system's errors
    about files and disks. Anything else is a bug and keeps its traceback. An
    interrupt (Ctrl-C) is one line too, and exit code 130 as a shell gives it; SIGTERM
    likewise, 143.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        from vscreen.pipeline.interrupts import Terminated, interrupts_outside_callbacks

        try:
            with interrupts_outside_callbacks(terminate=True):
                return func(*args, **kwargs)
        except VscreenError as exc:
            typer.echo(f"error: {exc}", err=True)
        except OSError as exc:
            where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
            typer.echo(f"error: {exc.strerror or exc}{where}", err=True)
        except (KeyboardInterrupt, SystemError) as exc:
            # numba calls Python back from compiled code, where an interrupt
            # becomes "SystemError: ... returned a result with an exception set"
            if (interrupt := _interrupt(exc)) is None:
                raise
            term = isinstance(interrupt, Terminated)
            typer.echo(
                f"{'terminated (SIGTERM)' if term else 'interrupted'}: a file being written "
                "is left as it was (each is replaced only when complete)",
                err=True,
            )
            raise typer.Exit(143 if term else 130) from None
        raise typer.Exit(2)

    return wrapper


def _command() -> str:
    """The command line as typed, for the store's provenance."""
    return shlex.join(["vscreen"] + sys.argv[1:])


@contextlib.contextmanager
def _progress(label: str):
    """A progress bar on stderr; yields the ``progress(done, total)`` callback stages take."""
    with typer.progressbar(length=1, label=label, file=sys.stderr) as bar:

        def update(done: int, total: int) -> None:
            bar.length = max(total, 1)
            bar.update(done - bar.pos)

        yield update


def _simulator_ready() -> None:
    """Load the compiled simulator; the first time on a machine it compiles, and says so."""
    from vscreen.model.simulator import COMPILE_S, load_kernels

    load_kernels(
        lambda: typer.echo(
            f"vscreen: compiling the simulator, once: ~{COMPILE_S} s (cached for later runs)",
            err=True,
        )
    )


ParamsOpt = Annotated[
    Path | None,
    typer.Option(
        "--params",
        help="TOML parameter file (Table 1 values for anything it omits).",
        dir_okay=False,
    ),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON record on stdout.")]


@app.command(short_help="Simulate the screen and summarise its nominal phase.")
@user_errors
def simulate(
    params: ParamsOpt = None,
    scenario: Annotated[
        ScenarioKind,
        typer.Option(help="full: rest, start-up, nominal, run-down; nominal: steady state only."),
    ] = ScenarioKind["full"],
    t_nominal: Annotated[float, typer.Option("--t-nominal", help="Nominal phase [s].")] = 20.0,
    control: Annotated[
        Control,
        typer.Option(
            help="No dampers, constant 0 A or 1 A, active (Eq. 12), semi-active (Eq. 13)."
        ),
    ] = Control["none"],
    dalpha: Annotated[
        str,
        typer.Option(
            help="Controller phase shift Delta alpha_alg (Eq. 12): radians, -0.75pi, pi/4, 45deg.",
            allow_dash=True,
        ),
    ] = "0",
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Write the run to this HDF5 file.")
    ] = None,
    plot: Annotated[
        Path | None,
        typer.Option(
            "--plot",
            help="Write PNG figures here (holds the whole run in memory).",
            file_okay=False,
        ),
    ] = None,
    output_hz: Annotated[
        float | None,
        typer.Option(
            "--output-hz",
            help="Record at this rate [Hz] (the sampling frequency divided by a whole "
            "number; the integration step stays).",
        ),
    ] = None,
    as_json: JsonOpt = False,
) -> None:
    """Simulate the screen (Sec. 2-4 of the paper) and summarise the nominal phase.

    The run is streamed to the output file a minute at a time, so its length is
    bounded by the disk, not by memory (except with --plot).
    """
    from vscreen.model.simulator import Scenario
    from vscreen.pipeline.simulation import run_simulation

    sc = Scenario(
        kind=scenario.value,
        control=control.value,
        dalpha=parse_angle(dalpha),
        t_nominal=t_nominal,
    )
    model = _model(params)
    _simulator_ready()
    if not as_json:
        typer.echo(f"simulating: {sc.kind} scenario, control {sc.control} ...", err=True)
    with _progress("simulate") if not as_json else contextlib.nullcontext() as progress:
        run = run_simulation(
            scenario=sc,
            output=output,
            params=model,
            command=_command(),
            keep=plot is not None,
            output_hz=output_hz,
            progress=progress,
        )
    record = run.to_json()
    if plot is not None:
        from vscreen.reports.simfigures import plot_simulation

        record["figures"] = [str(p) for p in plot_simulation(run.result, run.summary, plot)]
    if as_json:
        _emit_json(record)
        return
    s = run.summary
    typer.echo(f"exciter frequency   {s.exciter_frequency_hz:8.3f} Hz")
    typer.echo(f"amplitude x_s, z_s  {s.amplitude_x_mm:8.3f} {s.amplitude_z_mm:8.3f} mm")
    typer.echo(f"amplitude phi_s     {s.amplitude_phi_deg:8.4f} deg")
    typer.echo(f"acceleration        {s.acceleration_amplitude_ms2:8.2f} m/s^2 (at l_a, h_a)")
    typer.echo(f"J_TL                {s.j_tl:8.3f}")
    if s.run_down_s is not None:
        typer.echo(f"run-down            {s.run_down_s:8.2f} s")
    for w in run.result.warnings:
        typer.echo(f"warning: {w}", err=True)
    for key in ("store", "figures"):
        if record.get(key):
            typer.echo(f"{key:<20}{record[key]}")


@app.command("frequency-response")
@user_errors
def frequency_response_cmd(
    params: ParamsOpt = None,
    control: Annotated[
        PassiveControl, typer.Option(help="No dampers, or dampers at constant 0 A or 1 A.")
    ] = PassiveControl["none"],
    plot: Annotated[
        Path | None, typer.Option("--plot", help="Write a PNG figure here.", file_okay=False)
    ] = None,
    nominal_hz: Annotated[
        float | None,
        typer.Option(
            "--nominal-hz",
            min=0.1,
            help="Normalise at this exciter frequency [Hz] (default: the model's own "
            "nominal speed without dampers; the paper's is 19.2 Hz).",
        ),
    ] = None,
    as_json: JsonOpt = False,
) -> None:
    """Steady-state normalised amplitudes over exciter frequency (Sec. 3.4, Fig. 12)."""
    from vscreen.model.frequency import (
        frequency_response,
        natural_frequencies,
    )

    p = _model(params)
    _simulator_ready()
    with _progress("frequency response") as progress:
        fr = frequency_response(p, f_nominal=nominal_hz, control=control.value, progress=progress)
    record = {
        "resonance_hz": fr.resonance_hz,
        "natural_frequency_hz": list(natural_frequencies(p)),
        "f_nominal_hz": fr.f_nominal,
        "frequency_hz": fr.frequency_hz.tolist(),
        "normalised": {k: fr.normalised[i].tolist() for i, k in enumerate(("x", "z", "phi"))},
        "rms_nominal": dict(zip(("x_m", "z_m", "phi_rad"), fr.rms_nominal.tolist(), strict=True)),
        "control": control.value,
    }
    if plot is not None:
        from vscreen.reports.simfigures import plot_frequency_response

        record["figure"] = str(plot_frequency_response(fr, plot))
    if as_json:
        _emit_json(record)
        return
    peaks = fr.normalised.max(axis=1)
    typer.echo(f"normalised at {fr.f_nominal:.2f} Hz (A_n)")
    for i, k in enumerate(("x", "z", "phi")):
        typer.echo(f"resonance {k:<4} {fr.resonance_hz[k]:6.2f} Hz, peak {peaks[i]:6.2f} x A_n")
    if "figure" in record:
        typer.echo(f"figure         {record['figure']}")


@app.command()
@user_errors
def twin(
    out_dir: Annotated[
        Path, typer.Argument(help="Folder to write the campaign into.", file_okay=False)
    ],
    seed: Annotated[int, typer.Option(help="Random seed: same seed, same bytes.")] = 0,
    params: ParamsOpt = None,
    sensors: Annotated[
        Path | None,
        typer.Option(
            "--sensors",
            help="TOML sensor layout: [[accelerometer]] tables with id, model, "
            "position_m and mount_angle_deg (default: Sec. 3.2's four sensors).",
            dir_okay=False,
        ),
    ] = None,
    as_json: JsonOpt = False,
) -> None:
    """Write a digital twin of the paper's campaign (raw files, manifest, truth)."""
    from vscreen.pipeline.twin import TWIN_SENSORS, load_layout, write_twin

    model = _model(params)
    layout = load_layout(sensors) if sensors else TWIN_SENSORS
    _simulator_ready()
    with _progress("twin") as progress:
        res = write_twin(out_dir, seed, model, progress=progress, layout=layout)
    if as_json:
        _emit_json(res.to_json())
        return
    for p in res.files:
        typer.echo(str(p))


@app.command()
@user_errors
def ingest(
    raw_dir: Annotated[
        Path, typer.Argument(help="Folder with campaign.toml and the raw files.", file_okay=False)
    ],
    store: Annotated[
        Path | None,
        typer.Option("--store", help="HDF5 store to write (default: campaign.h5 here)."),
    ] = None,
    force: Annotated[
        bool,
        typer.Option(
            "--force", help="Replace a file at --store that is not a campaign store, or damaged."
        ),
    ] = False,
    skip_bad: Annotated[
        bool,
        typer.Option(
            "--skip-bad",
            help="Ingest the records that pass; record the refused ones in the store.",
        ),
    ] = False,
    as_json: JsonOpt = False,
) -> None:
    """Read, check and convert a raw campaign into one HDF5 store."""
    from vscreen.pipeline.ingest import run_ingest

    if not as_json:
        typer.echo(f"ingesting {raw_dir} ...", err=True)
    res = run_ingest(raw_dir, store, command=_command(), force=force, skip_bad=skip_bad)
    if as_json:
        _emit_json(res.to_json())
        return
    for rec in res.screen_records:
        s = rec.summary
        typer.echo(
            f"screen run {s.name}: {s.nominal_frequency_hz:.3f} Hz, x_a {s.amplitude_x_mm:.3f}"
            f" mm, z_a {s.amplitude_z_mm:.3f} mm, phi {s.amplitude_phi_deg:.4f} deg, "
            f"J_TL {s.j_tl:.3f}"
        )
    for rec in res.damper_records:
        t = rec.test
        n = len(rec.segments)
        typer.echo(f"damper test {t.name}: {n} segment{'s' * (n != 1)}, {t.excitation}")
        for s in rec.segments:
            lo, hi = s.frequency_range_hz
            freq = f"{s.frequency_hz:6.3f} Hz" if lo == hi else f"{lo:.3g}-{hi:.3g} Hz"
            level = (
                f"{s.level:5.2f}" if s.level_range is None else "{:g}-{:g}".format(*s.level_range)
            )
            typer.echo(
                f"  {level} {t.level_unit}  {1e3 * s.amplitude_m:6.3f} mm  "
                f"{freq}  force {s.force_amplitude_n:8.1f} N"
            )
    for w in res.warnings:
        typer.echo(f"warning: {w}", err=True)
    replaced = res.replaced_in_words()
    typer.echo(f"store {res.store}{' (unchanged)' if res.unchanged else ''}")
    if replaced:
        typer.echo(f"  {replaced}")


@app.command()
@user_errors
def inspect(
    file: Annotated[Path, typer.Argument(help="One raw file.", dir_okay=False)],
    sheet: Annotated[
        str | None, typer.Option("--sheet", help="The sheet of an Excel workbook.")
    ] = None,
    time_column: Annotated[
        str | None, typer.Option("--time-column", help="The time column, where not 'time'.")
    ] = None,
    sample_rate_hz: Annotated[
        float | None,
        typer.Option("--sample-rate-hz", help="Rate of a file without a time column [Hz]."),
    ] = None,
    columns: Annotated[
        str | None,
        typer.Option(
            "--columns",
            help='Names of a file without a line of names, e.g. "time (s),x (mm),force (N)".',
        ),
    ] = None,
    kind: Annotated[
        str,
        typer.Option(
            "--as",
            help="The entry to propose: damper_test, screen_run, or auto (a screen run "
            "for a logger's log of four channels or more, none named a force or a "
            "displacement).",
        ),
    ] = "auto",
    as_json: JsonOpt = False,
) -> None:
    """Show what ingest reads in one raw file, and a manifest entry to start from."""
    from vscreen.pipeline.inspection import KINDS, inspect_file

    if kind not in KINDS:
        raise OptionError(f"--as {kind!r}: expected one of {', '.join(KINDS)}")
    named = tuple(c.strip() for c in columns.split(",")) if columns else ()
    res = inspect_file(
        file,
        columns=named,
        sheet=sheet,
        time_column=time_column,
        sample_rate_hz=sample_rate_hz,
        kind=kind,
    )
    if as_json:
        _emit_json(res.to_json())
        return
    started = f", from {res.started}" if res.started else ""
    typer.echo(
        f"{res.file}: {res.format}, {res.samples} samples at {res.sample_rate_hz:.6g} Hz "
        f"({res.duration_s:.6g} s{started}), {res.events} events"
    )
    for k, v in res.header.items():
        typer.echo(f"  {k}: {v}")
    typer.echo(f"  {'column':<28} {'unit':<8} {'read as':<12} {'min':>12} {'max':>12} missing")
    for c in res.columns:
        note = f"  not usable: {c.usable}" if c.usable else ""
        typer.echo(
            f"  {c.name:<28} {c.unit:<8} {c.si_unit:<12} {c.minimum:12.6g} {c.maximum:12.6g} "
            f"{c.missing:7d}{note}"
        )
    for w in res.warnings:
        typer.echo(f"warning: {w}", err=True)
    typer.echo("\n# a manifest entry to start from (campaign.toml):\n" + res.manifest)


ModelOpt = Annotated[
    str,
    typer.Option(
        "--model",
        help="Damper model class: eq11 (the paper's), eq11tanh, spencer, eq11play, or "
        "auto (every class; the best at predicting records it did not see; eq11play only "
        "when the cases reverse at different rates).",
    ),
]


def _check_model(model: str) -> None:
    from vscreen.model.dampers import MODEL_CLASSES

    if model != "auto" and model not in MODEL_CLASSES:
        raise OptionError(f"--model {model!r}: expected auto or one of {', '.join(MODEL_CLASSES)}")


FreeNOpt = Annotated[
    bool, typer.Option("--free-n", help="Fit the Bouc-Wen exponent n too (default n = 2).")
]


@app.command()
@user_errors
def identify(
    target: Annotated[
        Target, typer.Option(help="damper: Bouc-Wen per current level; screen: suspension + motor.")
    ],
    store: Annotated[
        Path, typer.Option("--store", help="Campaign store from vscreen ingest.", dir_okay=False)
    ] = Path("campaign.h5"),
    free_n: FreeNOpt = False,
    params: ParamsOpt = None,
    model: ModelOpt = "eq11",
    holdout: Annotated[
        str | None,
        typer.Option(
            "--holdout",
            help="Damper cases (a test's name or its case) to leave out of the fit and "
            "predict, NAME[,NAME...].",
        ),
    ] = None,
    report: Annotated[
        bool, typer.Option("--report", help="Print each fit's full report (lmfit style).")
    ] = False,
    as_json: JsonOpt = False,
) -> None:
    """Identify model parameters from an ingested campaign (Sec. 3.3, 3.6)."""
    from vscreen.pipeline.identify import identify_damper, identify_screen

    _check_model(model)
    if target is Target.screen and (model != "eq11" or holdout):
        raise OptionError("--model and --holdout apply to --target damper only")
    held = tuple(h.strip() for h in holdout.split(",") if h.strip()) if holdout else ()
    if target is Target.screen:
        _simulator_ready()
    with _progress(f"identify {target.value}") as progress:
        if target is Target.screen:
            res = identify_screen(store, _base(params), command=_command(), progress=progress)
        else:
            res = identify_damper(
                store,
                free_n=free_n,
                command=_command(),
                progress=progress,
                model=model,
                holdout=held,
            )
    if as_json:
        _emit_json(res.to_json())
        return
    if target is Target.screen:
        if report:
            for name, f in res.runs.items():
                typer.echo(f"run {name}\n{f.fit_report()}")
        for key, p in res.parameters.items():
            flag = "" if p.determined else "  (poorly determined)"
            typer.echo(f"{key:<10} {p.value:12.5g} +- {p.stderr:.2g} {p.unit}{flag}")
    else:
        _echo_damper(res, report)
    for w in res.warnings:
        typer.echo(f"warning: {w}", err=True)
    typer.echo(f"stored in {res.store} (identification/{target.value}), {res.seconds:.1f} s")


def _echo_damper(res, report: bool) -> None:
    """The damper identification as text: the choice, then per level NRMSE and parameters."""
    from vscreen.pipeline.identify import lags_in_words

    u = res.level_unit
    if res.scores:
        score = ", ".join(f"{k} {v:.4f}" for k, v in res.scores.items())
        typer.echo(f"model {res.model_class} (auto; {res.score or 'score'} {score})")
    else:
        typer.echo(f"model {res.model_class}")
    if res.level_lag_s is not None:
        typer.echo(
            f"one fit of the records' level histories at {res.fits[0].current_a:g} and "
            f"{res.fits[-1].current_a:g} {u}, the field lagging the command by "
            f"{lags_in_words(res.level_lag_s, res.level_lag_down_s)}"
        )
    for f in res.fits:
        if report:
            typer.echo(f"{f.current_a:g} {u}\n{f.fit_report()}")
            continue
        nr = ", ".join(f"{k} {v:.3f}" for k, v in f.record_nrmse.items())
        level = f"{f.current_a:5.2f}" if res.level_lag_s is None else f"{f.current_a:g}"
        typer.echo(f"{level} {u}  NRMSE {nr}")
        if f.holdout_nrmse:
            loo = ", ".join(f"{k} {v:.3f}" for k, v in f.holdout_nrmse.items())
            typer.echo(f"        leave-one-out {loo}")
        if f.heldout_nrmse:
            ho = ", ".join(f"{k} {v:.3f}" for k, v in f.heldout_nrmse.items())
            typer.echo(f"        held out      {ho}")
        if agree := res.agreement.get(f.current_a):
            fl = ", ".join(f"{k} {a.floor_nrmse:.3f}" for k, a in agree.items())
            typer.echo(f"        agreement floor {fl}")
        for p in f.parameters.values():
            flag = "" if p.determined else "  (undetermined)"
            cases = f" (cases +- {p.case_stderr:.2g})" if p.case_stderr is not None else ""
            typer.echo(
                f"        {p.name:<20} {p.value:12.5g} +- {p.stderr:.2g}{cases} {p.unit}{flag}"
            )


StoreOpt = Annotated[
    Path, typer.Option("--store", help="Campaign store from vscreen ingest.", dir_okay=False)
]
SchedulerOpt = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        help="Dask scheduler address (tcp://host:8786) to run the simulations on; "
        "needs vscreen[dask]. Local processes by default.",
    ),
]


@app.command()
@user_errors
def predict(
    target: Annotated[Target, typer.Option(help="damper: apply an identified damper model.")],
    model: Annotated[
        Path,
        typer.Option(
            "--model", help="Campaign store whose identified damper model to apply.", dir_okay=False
        ),
    ],
    store: Annotated[
        Path,
        typer.Option(
            "--store", help="Campaign store with the damper records to predict.", dir_okay=False
        ),
    ] = Path("campaign.h5"),
    level_lag_ms: Annotated[
        float | None,
        typer.Option(
            "--level-lag-ms",
            min=0.0,
            help="For records whose level switches: the field's lag behind the commanded "
            "level [ms] (a coil's time constant), in place of the identified one; a model "
            "fitted at constant levels has none.",
        ),
    ] = None,
    as_json: JsonOpt = False,
) -> None:
    """Predict the damper records of one store with the model identified in another."""
    from vscreen.pipeline.predict import predict_damper

    if target is not Target.damper:
        raise OptionError("predict: only --target damper is available")
    lag = None if level_lag_ms is None else 1e-3 * level_lag_ms
    res = predict_damper(model, store, command=_command(), level_lag_s=lag)
    if as_json:
        _emit_json(res.to_json())
        return
    typer.echo(f"model {res.model['class']} from {res.model['store']}")
    for r in res.records:
        floor = "" if r.agreement_floor is None else f"  agreement floor {r.agreement_floor:.3f}"
        level = (
            f"{r.level:5.2f}" if r.level_range is None else "{:.3g}-{:.3g}".format(*r.level_range)
        )
        typer.echo(
            f"  {r.name:<20} {level} {r.level_unit}  NRMSE {r.nrmse:.3f}  "
            f"peak force error {r.peak_force_error_n:+8.1f} N  ({r.n_samples} samples){floor}"
        )
    typer.echo(f"worst NRMSE {res.worst_nrmse:.3f}")
    for w in res.warnings:
        typer.echo(f"warning: {w}", err=True)
    typer.echo(f"stored in {res.store} (prediction/damper), {res.seconds:.1f} s")


@app.command()
@user_errors
def validate(
    store: StoreOpt = Path("campaign.h5"),
    params: ParamsOpt = None,
    scheduler: SchedulerOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Validate the trajectory controller in simulation with the identified models (Sec. 4)."""
    from vscreen.pipeline.validate import run_validation

    _simulator_ready()
    with _progress("validate") as progress:
        res = run_validation(
            store, _base(params), scheduler=scheduler, progress=progress, command=_command()
        )
    if as_json:
        _emit_json(res.to_json())
        return
    n = res.nominal
    typer.echo(
        f"nominal point (no dampers): {n['frequency_hz']:.2f} Hz, x {n['amplitude_x_mm']:.2f} mm,"
        f" z {n['amplitude_z_mm']:.2f} mm (Fig. 12's A_n, Fig. 21's piston)"
    )
    for d, j in sorted(res.j_tl.items()):
        typer.echo(f"semi-active dalpha {d / math.pi:+.4f} pi: J_TL {j:.3f}")
    for w in res.warnings:
        typer.echo(f"warning: {w}", err=True)
    typer.echo(f"stored in {res.store} (validation), {res.seconds:.1f} s")


@app.command()
@user_errors
def report(
    store: StoreOpt = Path("campaign.h5"),
    output: Annotated[
        Path, typer.Option("-o", "--output", help="HTML file to write.", dir_okay=False)
    ] = Path("report.html"),
    truth: Annotated[
        Path | None,
        typer.Option(
            "--truth",
            help="Parameters to compare with in Table 1 (a twin's truth/truth.toml).",
            exists=True,
            dir_okay=False,
        ),
    ] = None,
    params: ParamsOpt = None,
    validate: Annotated[
        bool,
        typer.Option(
            "--validate",
            help="Run the validation first when the store's is missing or stale.",
        ),
    ] = False,
    scheduler: SchedulerOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Write the HTML report of a validated campaign store (--validate: validate first)."""
    from vscreen.reports.campaign import report_campaign

    if validate:
        _simulator_ready()
    with _progress("validate") if validate else contextlib.nullcontext() as progress:
        res = report_campaign(
            store,
            output,
            truth,
            _base(params),
            validate=validate,
            scheduler=scheduler,
            command=_command(),
            progress=progress,
        )
    if as_json:
        _emit_json(res.to_json())
        return
    for stage, items in res.report.warnings.items():
        for w in items:
            typer.echo(f"warning ({stage}): {w}", err=True)
    typer.echo(f"wrote {res.report.html} ({len(res.report.figures)} figures)")


@app.command()
@user_errors
def run(
    raw_dir: Annotated[
        Path,
        typer.Argument(
            help="Folder with campaign.toml and the raw files.", exists=True, file_okay=False
        ),
    ],
    out: Annotated[
        Path, typer.Option("--out", help="Folder for campaign.h5 and report.html.")
    ] = Path("vscreen-out"),
    params: ParamsOpt = None,
    free_n: FreeNOpt = False,
    model: ModelOpt = "eq11",
    scheduler: SchedulerOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Ingest, identify damper and screen, validate and report, in one go."""
    from vscreen.reports.campaign import run_campaign

    _check_model(model)
    _simulator_ready()
    res = run_campaign(
        raw_dir,
        out,
        _base(params),
        scheduler=scheduler,
        command=_command(),
        log=lambda msg: typer.echo(f"[vscreen run] {msg} ...", err=True),
        free_n=free_n,
        model=model,
    )
    if as_json:
        _emit_json(res.to_json())
        return
    for stage, items in res.report.warnings.items():
        typer.echo(f"{stage}: {len(items)} warning(s) (listed in the report)", err=True)
    took = ", ".join(f"{k} {v:.0f} s" for k, v in res.stage_seconds.items())
    typer.echo(f"wrote {res.report.html} in {res.seconds:.0f} s ({took})")


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
