"""Model parameters as frozen dataclasses, defaults from Table 1 of the paper.

Every field carries its unit and provenance in ``dataclasses.field`` metadata
(``unit``, ``source``, ``sign``), so that validation, parameter files and the
report read them from one place. Positions are signed, in the riddle frame
(``l`` toward the discharge end, ``h`` up, origin at the riddle's centre of
mass); see ``docs/model.md``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from vscreen.model.errors import VscreenError

__all__ = [
    "at_sample_rate",
    "MACHINE_KEYS",
    "BoucWenParams",
    "BoucWenPlayParams",
    "BoucWenTanhParams",
    "DamperModel",
    "SpencerParams",
    "ControllerParams",
    "DamperParams",
    "ModelParams",
    "MotorParams",
    "NumericsParams",
    "ScreenParams",
    "ParameterError",
    "dotted_info",
    "field_info",
    "get_dotted",
    "in_tables",
    "validate",
]


class ParameterError(VscreenError, ValueError):
    """A parameter value is invalid; the message names the key."""


def _p(default: float, unit: str, source: str, sign: str = "positive") -> float:
    """A float field; ``sign`` is one of 'positive', 'nonnegative', 'any'."""
    return field(default=default, metadata={"unit": unit, "source": source, "sign": sign})


@dataclass(frozen=True)
class ScreenParams:
    """Riddle, suspension and exciter-axis geometry (Sec. 2.1, Table 1)."""

    m_s: float = _p(102.6, "kg", "Table 1")
    """Riddle mass [kg]."""
    I_s: float = _p(14.78, "kg m^2", "Table 1")
    """Riddle moment of inertia about its centre of mass [kg m^2]."""
    l_er: float = _p(0.011, "m", "Table 1", "any")
    """Exciter axis, longitudinal position [m]."""
    h_er: float = _p(0.048, "m", "Table 1", "any")
    """Exciter axis, height [m]."""
    l_sf: float = _p(0.34, "m", "Table 1 (signed: front)", "any")
    """Front suspension point, longitudinal position [m]."""
    h_sf: float = _p(0.14, "m", "Table 1", "any")
    """Front suspension point, height [m]."""
    l_sr: float = _p(-0.35, "m", "Table 1 (signed: rear)", "any")
    """Rear suspension point, longitudinal position [m]."""
    h_sr: float = _p(0.08, "m", "Table 1", "any")
    """Rear suspension point, height [m]."""
    k_sx: float = _p(44966.0, "N/m", "Table 1, tuned")
    """Horizontal stiffness of one suspension part (front or rear) [N/m]."""
    k_sz: float = _p(57094.0, "N/m", "Table 1, tuned")
    """Vertical stiffness of one suspension part [N/m]."""
    c_xs: float = _p(800.0, "N s/m", "Table 1, tuned", "nonnegative")
    """Horizontal viscous damping at the centre of mass [N s/m]."""
    c_zs: float = _p(800.0, "N s/m", "Table 1, tuned", "nonnegative")
    """Vertical viscous damping at the centre of mass [N s/m]."""
    c_phi: float = _p(31.0, "N m s/rad", "Table 1, tuned", "nonnegative")
    """Rotary viscous damping of the riddle [N m s/rad]."""
    f_phi: float = _p(1.4, "N m", "Table 1, tuned", "nonnegative")
    """Rotary dry friction of the riddle [N m]."""
    g: float = _p(9.81, "m/s^2", "standard gravity (rounded, as in the paper's era)")
    """Gravitational acceleration [m/s^2]."""


@dataclass(frozen=True)
class MotorParams:
    """Induction motor and unbalanced-mass exciter (Sec. 2.1, 3.1, Eq. 1, Table 1)."""

    m_e: float = _p(32.4, "kg", "Table 1")
    """Mass of the rotating exciter part [kg]."""
    I_er: float = _p(0.14, "kg m^2", "Table 1")
    """Exciter moment of inertia about its rotation axis [kg m^2]."""
    r_e: float = _p(0.007, "m", "Table 1")
    """Eccentricity: axis to centre of the exciter mass [m]."""
    p_e: float = _p(1.25, "1", "Table 1 (belt ratio)")
    """Transmission ratio, motor speed / exciter speed [-]."""
    P_m: float = _p(750.0, "W", "Table 1 (nameplate)")
    """Rated motor power [W]."""
    f_m0: float = _p(25.0, "Hz", "Table 1 (4 poles, 50 Hz mains)")
    """Synchronous motor speed alpha_dot_m0 / 2 pi [Hz]."""
    f_mn: float = _p(1400 / 60, "Hz", "Table 1 (1400 rpm nameplate, printed as 23.3 Hz)")
    """Nominal motor speed alpha_dot_mn / 2 pi [Hz]."""
    M_n: float = _p(5.12, "N m", "Table 1")
    """Nominal torque [N m]."""
    M_k: float = _p(13.31, "N m", "Table 1 (2.6 M_n)")
    """Maximum (breakdown) torque of the running branch [N m]."""
    M_a: float = _p(12.29, "N m", "Table 1 (2.4 M_n)")
    """Starting torque, maximum of the start-up branch [N m]."""
    s_k: float = _p(0.333, "1", "Table 1")
    """Slip at maximum torque M_k [-]."""
    f_th: float = _p(10.57, "Hz", "Table 1")
    """Branch threshold alpha_dot_m,th / 2 pi of Eq. (1) [Hz]."""
    f_alpha_m: float = _p(2.24, "N m", "Table 1, tuned", "nonnegative")
    """Rotary dry friction of the motor, at the motor shaft [N m]."""

    @property
    def s_n(self) -> float:
        """Nominal slip (derived, Table 1 gives 0.067) [-]."""
        return 1.0 - self.f_mn / self.f_m0


@dataclass(frozen=True)
class BoucWenParams:
    """Bouc-Wen model of one MR damper at one constant current (Eq. 11)."""

    current: float = _p(0.0, "A", "Table 1", "nonnegative")
    """Control current of this model [A]."""
    alpha: float = _p(211310.0, "1/m^n", "Table 1, identified", "any")
    """alpha_bw [1/m^n]."""
    beta: float = _p(-167290.0, "1/m^n", "Table 1, identified", "any")
    """beta_bw [1/m^n]."""
    A: float = _p(44024.0, "1", "Table 1, identified")
    """A_bw [-]: slope dp/dx at p = 0 (p in metres of displacement is A x)."""
    gamma: float = _p(32.6, "N/m", "Table 1, identified", "any")
    """gamma_bw [N per unit of p]."""
    c: float = _p(878.0, "N s/m", "Table 1, identified", "nonnegative")
    """Viscous coefficient c_bw [N s/m]."""
    n: float = _p(2.0, "1", "Table 1")
    """Exponent n_bw [-]."""


@dataclass(frozen=True)
class BoucWenTanhParams:
    """Eq. (11) with a saturating viscous term ``f_v tanh(v / v_v)`` at one control level
    (:mod:`vscreen.model.dampers`)."""

    bw: BoucWenParams = field(default_factory=BoucWenParams)
    """The Eq. (11) part (its ``c`` is the high-velocity slope)."""
    f_v: float = _p(0.0, "N", "identified", "nonnegative")
    """Force of the saturating viscous term [N]."""
    v_v: float = _p(0.01, "m/s", "identified")
    """Velocity over which that term saturates [m/s]."""

    @property
    def current(self) -> float:
        """Control level of this model [A or V]."""
        return self.bw.current


@dataclass(frozen=True)
class BoucWenPlayParams:
    """Eq. (11) with the tanh viscous term, a share of its hysteretic force moved through
    a play (backlash) operator of width ``gap``, at one control level
    (:mod:`vscreen.model.dampers`)."""

    base: BoucWenTanhParams = field(default_factory=BoucWenTanhParams)
    """Eq. (11) with the tanh term; its ``bw.gamma`` is the whole hysteretic force."""
    share: float = _p(0.0, "1", "identified", "nonnegative")
    """Share of the hysteretic force behind the play, in [0, 1) [-]."""
    gap: float = _p(0.0, "m", "identified", "nonnegative")
    """Width of the play: piston travel after a reversal before that share moves [m]."""

    @property
    def current(self) -> float:
        """Control level of this model [A or V]."""
        return self.base.current


@dataclass(frozen=True)
class SpencerParams:
    """Spencer et al. (1997) modified Bouc-Wen model at one control level, z saturating at 1
    (:mod:`vscreen.model.dampers`)."""

    current: float = _p(0.0, "A", "control level", "nonnegative")
    """Control level of this model [A or V]."""
    alpha: float = _p(100.0, "N", "identified", "nonnegative")
    """Hysteretic force alpha (z saturates at 1) [N]."""
    c0: float = _p(1000.0, "N s/m", "identified")
    """Viscous damping at large velocity c0 [N s/m]."""
    k0: float = _p(0.0, "N/m", "identified", "nonnegative")
    """Stiffness at large velocity k0 [N/m]."""
    c1: float = _p(1e4, "N s/m", "identified")
    """Series dashpot c1, the roll-off at low velocity [N s/m]."""
    k1: float = _p(0.0, "N/m", "identified", "nonnegative")
    """Accumulator stiffness k1 [N/m]."""
    A: float = _p(1e4, "1/m", "identified")
    """A [1/m]: 1/A is the yield displacement of z."""
    gamma: float = _p(6e3, "1/m^n", "identified", "any")
    """gamma [1/m^n] (gamma + beta = A: z saturates at 1)."""
    beta: float = _p(4e3, "1/m^n", "identified", "any")
    """beta [1/m^n]."""
    n: float = _p(2.0, "1", "Spencer et al. 1997")
    """Exponent n [-]."""


DamperModel = BoucWenParams | BoucWenTanhParams | BoucWenPlayParams | SpencerParams
"""Any model of the damper family at one control level."""


def _ub_default() -> BoucWenParams:
    return BoucWenParams(
        current=1.0, alpha=5840.0, beta=-4620.0, A=1216.0, gamma=1351.0, c=1341.5, n=2.0
    )


@dataclass(frozen=True)
class DamperParams:
    """Four MR dampers (front/rear, horizontal/vertical) and their bounds (Sec. 4.2, 4.3)."""

    l_mrf: float = _p(0.229, "m", "Table 1", "any")
    """Front damper attachment, longitudinal position [m]."""
    h_mrf: float = _p(0.040, "m", "Table 1", "any")
    """Front damper attachment, height [m]."""
    l_mrr: float = _p(-0.111, "m", "Table 1", "any")
    """Rear damper attachment, longitudinal position [m]."""
    h_mrr: float = _p(0.169, "m", "Table 1", "any")
    """Rear damper attachment, height [m]."""
    lb: DamperModel = field(default_factory=BoucWenParams)
    """Lower-bound model, 0 A (Table 1's Eq. 11; any class of the family)."""
    ub: DamperModel = field(default_factory=_ub_default)
    """Upper-bound model, 1 A (Table 1's Eq. 11; any class of the family)."""


@dataclass(frozen=True)
class ControllerParams:
    """Virtual-exciter trajectory controller (Eq. 12)."""

    n_mr_x: float = _p(2.0, "1", "Sec. 4.2 (two horizontal dampers)")
    """Number of horizontal dampers sharing F_alg,x [-]."""
    n_mr_z: float = _p(2.0, "1", "Sec. 4.2 (two vertical dampers)")
    """Number of vertical dampers sharing F_alg,z [-]."""


@dataclass(frozen=True)
class NumericsParams:
    """Numerical settings of the simulator (not physical parameters)."""

    substeps: float = _p(4.0, "1", "vscreen default (4 kHz RK4 at 1 kHz output)")
    """RK4 steps per output sample [-]."""
    eps_phi: float = _p(1e-3, "rad/s", "vscreen default")
    """Velocity scale of the smooth sign tanh(v/eps) in the riddle's dry friction [rad/s]."""
    eps_motor: float = _p(0.05, "rad/s", "vscreen default")
    """Velocity scale of the smooth sign in the motor's dry friction, at the motor [rad/s]."""


@dataclass(frozen=True)
class ModelParams:
    """Everything a simulation needs; ``ModelParams()`` is the paper's Table 1."""

    screen: ScreenParams = field(default_factory=ScreenParams)
    motor: MotorParams = field(default_factory=MotorParams)
    damper: DamperParams = field(default_factory=DamperParams)
    controller: ControllerParams = field(default_factory=ControllerParams)
    numerics: NumericsParams = field(default_factory=NumericsParams)
    fs: float = _p(1000.0, "Hz", "Table 1 (sampling frequency)")
    """Output sampling frequency [Hz]."""
    l_a: float = _p(0.051, "m", "Table 1 (mean sensor position)", "any")
    """Averaged sensor location, longitudinal [m]."""
    h_a: float = _p(0.117, "m", "Table 1 (mean sensor position)", "any")
    """Averaged sensor location, height [m]."""


def field_info(cls: type, name: str) -> dict:
    """Unit, source and sign rule of field ``name`` of dataclass ``cls``."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            return dict(f.metadata)
    raise KeyError(name)


def validate(obj, prefix: str = "") -> None:
    """Check every float field of a parameter record (recursively).

    Raises
    ------
    ParameterError
        Naming the dotted key, for a non-finite value or a sign rule broken.
    """
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            validate(value, key + ".")
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{key}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ParameterError(f"{key}: must be finite, got {value!r}")
        sign = f.metadata.get("sign", "any")
        if sign == "positive" and not value > 0:
            raise ParameterError(f"{key}: must be > 0 [{f.metadata['unit']}], got {value!r}")
        if sign == "nonnegative" and value < 0:
            raise ParameterError(f"{key}: must be >= 0 [{f.metadata['unit']}], got {value!r}")
    if isinstance(obj, NumericsParams) and obj.substeps != int(obj.substeps):
        raise ParameterError(f"{prefix}substeps: must be a whole number, got {obj.substeps!r}")
    if isinstance(obj, MotorParams) and not obj.f_mn < obj.f_m0:
        raise ParameterError(f"{prefix}f_mn: nominal speed must be below synchronous f_m0")
    if isinstance(obj, NumericsParams) and not 1 <= obj.substeps <= 64:
        raise ParameterError(f"{prefix}substeps: must be between 1 and 64, got {obj.substeps!r}")
    if isinstance(obj, MotorParams) and not obj.I_er > obj.m_e * obj.r_e * obj.r_e:
        raise ParameterError(
            f"{prefix}I_er: must exceed m_e r_e^2 = {obj.m_e * obj.r_e * obj.r_e:g} kg m^2 "
            "(inverted Steiner gives I_em > 0)"
        )


MACHINE_KEYS = (
    *(f"screen.{k}" for k in ("m_s", "I_s", "l_er", "h_er", "l_sf", "h_sf", "l_sr", "h_sr")),
    *(
        f"motor.{k}"
        for k in ("m_e", "I_er", "r_e", "p_e", "P_m", "f_m0", "f_mn", "M_n", "M_k", "M_a")
    ),
    "motor.s_k",
    "motor.f_th",
    *(f"damper.{k}" for k in ("l_mrf", "h_mrf", "l_mrr", "h_mrr")),
)
"""What describes a screen and is measured or taken from drawings and nameplates, not
identified: riddle mass and inertia, spring and exciter positions, exciter unbalance,
motor nameplate and torque curve, damper mounting (dotted paths in ModelParams)."""


def at_sample_rate(params: ModelParams, fs: float) -> ModelParams:
    """``params`` sampled at ``fs`` [Hz] (a logger's rate), with as many RK4 substeps as
    keep the step at or under ``params``' own (the default 1 kHz x 4: 500 Hz gets 8,
    2 kHz 2; at most 64)."""
    if fs == params.fs:
        return params
    rk4_hz = params.fs * params.numerics.substeps
    substeps = float(min(64, max(1, math.ceil(rk4_hz / fs - 1e-9))))
    numerics = dataclasses.replace(params.numerics, substeps=substeps)
    return dataclasses.replace(params, fs=fs, numerics=numerics)


def get_dotted(params: ModelParams, key: str) -> float:
    """The value of a dotted parameter path (``"screen.m_s"``)."""
    obj = params
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def in_tables(tables: dict, key: str) -> bool:
    """Whether nested tables (a parameter file's) give the dotted parameter ``key``."""
    *path, name = key.split(".")
    for part in path:
        tables = tables.get(part, {})
    return name in tables


def dotted_info(key: str) -> dict:
    """Unit and source metadata of a dotted parameter path."""
    *path, name = key.split(".")
    obj = ModelParams()
    for part in path:
        obj = getattr(obj, part)
    return field_info(type(obj), name)
