"""A vehicle model in the paper's structure: eq 13 per attitude axis, eq 12 per translation.

Per attitude axis (roll φ, pitch θ), the autopilot of eq 13 written with physical
coefficients::

    φ̈ = −2ζωn·φ̇ − ωn²·φ + K·ωn²·φd(t − d·T)

with natural frequency ωn (rad/s), damping ratio ζ, DC gain K and a transport delay of d
whole ticks T. The paper's eq 13 is the case ωn² = 414.53, 2ζωn = 45.83, K·ωn² = 277.32
(roll, sign per erratum 2) and d = 0.

Per translational axis (x, y), the form of eq 12::

    ẍ = G·k·(CφSθCψ + SφSψ) − D·ẋ + B,     k = u1/(m g)

with gain G (m/s²), drag D (1/s) and bias B (m/s²). Table I's eq 11 is G = g, D = Kft/m,
B = 0; the paper's Vicon fit (eq 12) is G = 10.84, D = 0.37, B = 0.16 for x.

:meth:`VehicleModel.to_array` packs it for the ``identified`` plant kernel
(:func:`gcs.core.models.derivative_identified`), indices ``M_*`` below.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from gcs.core._validate import check_range

__all__ = [
    "MAX_DELAY_TICKS",
    "PAPER_MODEL",
    "TABLE_I_MODEL",
    "AttitudeAxis",
    "ThrustCurve",
    "TranslationAxis",
    "VehicleModel",
]

MAX_DELAY_TICKS: Final = 24
"""Longest command delay the plant holds, ticks (0.2 s at 120 Hz)."""

# Packed layout (the identified plant's kernel reads these)
M_ROLL_WN2 = 0
M_ROLL_2ZWN = 1
M_ROLL_KWN2 = 2
M_PITCH_WN2 = 3
M_PITCH_2ZWN = 4
M_PITCH_KWN2 = 5
M_X_GAIN = 6
M_X_DRAG = 7
M_X_BIAS = 8
M_Y_GAIN = 9
M_Y_DRAG = 10
M_Y_BIAS = 11
M_ROLL_DELAY = 12
M_PITCH_DELAY = 13
M_SIZE = 14


@dataclasses.dataclass(frozen=True, kw_only=True)
class AttitudeAxis:
    """One attitude axis of eq 13.

    Attributes:
        wn: Natural frequency ωn, rad/s, in (0, 200].
        zeta: Damping ratio ζ, in (0, 10].
        dc_gain: Steady-state attitude per commanded attitude K, in (0, 5].
        delay_ticks: Command delay d, whole ticks in [0, MAX_DELAY_TICKS].
    """

    wn: float
    zeta: float
    dc_gain: float
    delay_ticks: int = 0

    def __post_init__(self) -> None:
        check_range("attitude", "wn", self.wn, lo=0.0, hi=200.0, lo_open=True, unit="rad/s")
        check_range("attitude", "zeta", self.zeta, lo=0.0, hi=10.0, lo_open=True, unit="")
        check_range("attitude", "dc_gain", self.dc_gain, lo=0.0, hi=5.0, lo_open=True, unit="")
        d = self.delay_ticks
        if isinstance(d, bool) or not isinstance(d, int) or not 0 <= d <= MAX_DELAY_TICKS:
            raise ValueError(
                f"attitude delay_ticks must be a whole number in [0, {MAX_DELAY_TICKS}], got {d!r}"
            )

    @classmethod
    def from_eq13(
        cls, *, damping: float, stiffness: float, input_gain: float, delay_ticks: int = 0
    ) -> AttitudeAxis:
        """From eq 13's printed coefficients: φ̈ = −damping·φ̇ − stiffness·φ + input·φd."""
        wn = math.sqrt(stiffness)
        return cls(
            wn=wn,
            zeta=damping / (2.0 * wn),
            dc_gain=input_gain / stiffness,
            delay_ticks=delay_ticks,
        )

    @property
    def eq13(self) -> tuple[float, float, float]:
        """(damping 2ζωn, stiffness ωn², input K·ωn²), eq 13's coefficients."""
        wn2 = self.wn * self.wn
        return 2.0 * self.zeta * self.wn, wn2, self.dc_gain * wn2


@dataclasses.dataclass(frozen=True, kw_only=True)
class TranslationAxis:
    """One translational axis of eq 12.

    Attributes:
        gain: G, m/s² per unit of thrust direction at hover thrust, in (0, 100].
        drag: D, 1/s, in [0, 50].
        bias: B, m/s², in [-10, 10].
    """

    gain: float
    drag: float
    bias: float = 0.0

    def __post_init__(self) -> None:
        check_range("translation", "gain", self.gain, lo=0.0, hi=100.0, lo_open=True, unit="m/s^2")
        check_range("translation", "drag", self.drag, lo=0.0, hi=50.0, unit="1/s")
        check_range("translation", "bias", self.bias, lo=-10.0, hi=10.0, unit="m/s^2")


@dataclasses.dataclass(frozen=True, kw_only=True)
class ThrustCurve:
    """A MAVLink vehicle's thrust map: u1 = m·g·(throttle / hover_throttle) ** exponent.

    Information for the operator (``gcs controller --hover-throttle``,
    ``--thrust-exponent``); the sim plants fly u1 in newtons and do not read it.

    Attributes:
        hover_throttle: The normalised thrust that holds m·g, in [0.05, 0.95].
        exponent: The curve's exponent, in [0.5, 3].
    """

    hover_throttle: float
    exponent: float = 1.0

    def __post_init__(self) -> None:
        check_range("thrust", "hover_throttle", self.hover_throttle, lo=0.05, hi=0.95, unit="")
        check_range("thrust", "exponent", self.exponent, lo=0.5, hi=3.0, unit="")


_ROLL: Final = AttitudeAxis.from_eq13(damping=45.83, stiffness=414.53, input_gain=277.32)
_PITCH: Final = AttitudeAxis.from_eq13(damping=42.57, stiffness=252.15, input_gain=183.62)


@dataclasses.dataclass(frozen=True, kw_only=True)
class VehicleModel:
    """The paper's model structure with its coefficients (default: eqs 12 and 13).

    Attributes:
        roll: Roll autopilot, eq 13.
        pitch: Pitch autopilot, eq 13.
        x: x translation, eq 12.
        y: y translation, eq 12 (the ÿ row in the physical frame, erratum 2).
        thrust: The thrust map of a MAVLink vehicle (``[thrust]``), or None.
    """

    roll: AttitudeAxis = _ROLL
    pitch: AttitudeAxis = _PITCH
    x: TranslationAxis = TranslationAxis(gain=10.84, drag=0.37, bias=0.16)
    y: TranslationAxis = TranslationAxis(gain=10.49, drag=0.18, bias=-0.28)
    thrust: ThrustCurve | None = None

    def to_array(self) -> npt.NDArray[np.float64]:
        """Packs the model for the kernels (order: ``M_*``)."""
        out = np.zeros(M_SIZE)
        out[M_ROLL_2ZWN], out[M_ROLL_WN2], out[M_ROLL_KWN2] = self.roll.eq13
        out[M_PITCH_2ZWN], out[M_PITCH_WN2], out[M_PITCH_KWN2] = self.pitch.eq13
        out[M_X_GAIN], out[M_X_DRAG], out[M_X_BIAS] = self.x.gain, self.x.drag, self.x.bias
        out[M_Y_GAIN], out[M_Y_DRAG], out[M_Y_BIAS] = self.y.gain, self.y.drag, self.y.bias
        out[M_ROLL_DELAY] = self.roll.delay_ticks
        out[M_PITCH_DELAY] = self.pitch.delay_ticks
        return out

    def as_dict(self) -> dict[str, Any]:
        """The coefficients by group and axis (``attitude.roll``, ``translation.x`` …, and
        ``thrust`` when the model has one)."""
        out: dict[str, Any] = {
            "attitude": {
                "roll": dataclasses.asdict(self.roll),
                "pitch": dataclasses.asdict(self.pitch),
            },
            "translation": {"x": dataclasses.asdict(self.x), "y": dataclasses.asdict(self.y)},
        }
        if self.thrust is not None:
            out["thrust"] = dataclasses.asdict(self.thrust)
        return out

    def to_toml(self, *, header: str = "") -> str:
        """TOML text that :meth:`from_toml` reads back exactly (floats in full precision)."""
        lines = [f"# {line}" for line in header.splitlines()]
        d = self.as_dict()
        for group in ("attitude", "translation"):
            for axis, values in d[group].items():
                lines.append(f"\n[{group}.{axis}]")
                lines += [f"{k} = {v!r}" for k, v in values.items()]
        if "thrust" in d:
            lines.append("\n[thrust]")
            lines += [f"{k} = {v!r}" for k, v in d["thrust"].items()]
        return "\n".join(lines).lstrip("\n") + "\n"

    @classmethod
    def from_mapping(cls, doc: Mapping[str, Any]) -> VehicleModel:
        """From ``{"attitude": {"roll": …, "pitch": …}, "translation": {"x": …, "y": …}}``;
        a missing axis or coefficient keeps the paper's; an unknown key is an error."""
        unknown = sorted(set(doc) - {"attitude", "translation", "thrust"})
        if unknown:
            raise ValueError(
                f"model: unknown table {unknown[0]!r}; allowed: attitude, translation, thrust"
            )
        kw: dict[str, Any] = {}
        if "thrust" in doc:
            thrust = doc["thrust"]
            if not isinstance(thrust, Mapping):
                raise ValueError("model: [thrust] must be a table")
            for key in sorted(set(thrust) - {"hover_throttle", "exponent"}):
                raise ValueError(
                    f"model: unknown key thrust.{key}; allowed: exponent, hover_throttle"
                )
            if "hover_throttle" not in thrust:
                raise ValueError("model: [thrust] needs hover_throttle")
            kw["thrust"] = ThrustCurve(**dict(thrust))
        for group, axes, kind in (
            ("attitude", ("roll", "pitch"), AttitudeAxis),
            ("translation", ("x", "y"), TranslationAxis),
        ):
            table = doc.get(group, {})
            if not isinstance(table, Mapping):
                raise ValueError(f"model: [{group}] must be a table")
            for name in sorted(set(table) - set(axes)):
                raise ValueError(f"model: unknown axis {group}.{name}; allowed: {', '.join(axes)}")
            for axis in axes:
                if axis not in table:
                    continue
                values = table[axis]
                if not isinstance(values, Mapping):
                    raise ValueError(f"model: [{group}.{axis}] must be a table")
                fields = {f.name for f in dataclasses.fields(kind)}
                for key in sorted(set(values) - fields):
                    raise ValueError(
                        f"model: unknown key {group}.{axis}.{key}; allowed: "
                        f"{', '.join(sorted(fields))}"
                    )
                base = dataclasses.asdict(getattr(PAPER_MODEL, axis))
                kw[axis] = kind(**{**base, **dict(values)})
        return cls(**kw)

    @classmethod
    def from_toml(cls, text: str) -> VehicleModel:
        """Parses the TOML written by :meth:`to_toml` (or by hand)."""
        try:
            doc = tomllib.loads(text)
        except RecursionError:
            raise ValueError("model: TOML nests too deep") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"model: not valid TOML ({exc})") from None
        return cls.from_mapping(doc)

    def perturbed(self, factors: Mapping[str, float]) -> VehicleModel:
        """This model with eq 13 coefficients scaled: keys ``roll_damping``,
        ``roll_stiffness``, ``roll_input`` (and ``pitch_…``), values the factors."""
        axes: dict[str, AttitudeAxis] = {}
        for name in ("roll", "pitch"):
            axis: AttitudeAxis = getattr(self, name)
            damping, stiffness, input_gain = axis.eq13
            axes[name] = AttitudeAxis.from_eq13(
                damping=damping * factors.get(f"{name}_damping", 1.0),
                stiffness=stiffness * factors.get(f"{name}_stiffness", 1.0),
                input_gain=input_gain * factors.get(f"{name}_input", 1.0),
                delay_ticks=axis.delay_ticks,
            )
        return dataclasses.replace(self, roll=axes["roll"], pitch=axes["pitch"])


PAPER_MODEL: Final = VehicleModel()
"""Eqs 12 and 13 as the paper printed them (signs per errata 1 and 2)."""

TABLE_I_MODEL: Final = VehicleModel(
    x=TranslationAxis(gain=9.8, drag=0.37 / 0.5, bias=0.0),
    y=TranslationAxis(gain=9.8, drag=0.37 / 0.5, bias=0.0),
)
"""Eq 13 with eq 11's translation under Table I (g, Kft/m): the ``autopilot`` plant."""
