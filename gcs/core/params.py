"""Vehicle parameters: the paper's Table I, validated, and loadable from TOML text."""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.core._validate import check_range

__all__ = ["FullModelParams", "VehicleParams"]


def _check_positive(owner: str, name: str, value: float, unit: str, *, upper: float) -> None:
    check_range(owner, name, value, lo=0.0, hi=upper, lo_open=True, unit=unit)


def _check_nonnegative(owner: str, name: str, value: float, unit: str, *, upper: float) -> None:
    check_range(owner, name, value, lo=0.0, hi=upper, unit=unit)


@dataclasses.dataclass(frozen=True, kw_only=True)
class VehicleParams:
    """Rigid-body and drag parameters of the vehicle (paper, Table I).

    Attributes:
        mass: m, kg.
        gravity: g, m/s^2 (the paper uses 9.8).
        arm_length: d, distance from a motor to the centre of mass, m.
        Ix: Roll moment of inertia, kg m^2.
        Iy: Pitch moment of inertia, kg m^2.
        Iz: Yaw moment of inertia, kg m^2.
        Kftx: Translational drag along x (eq 6), kg/s.
        Kfty: Translational drag along y (eq 6), kg/s.
        Kftz: Translational drag along z (eq 6), kg/s.
        Kfax: Rotational drag about x (eq 9), kg m^2/s (Table I prints kg/s).
        Kfay: Rotational drag about y (eq 9).
        Kfaz: Rotational drag about z (eq 9).
    """

    mass: float = 0.5
    gravity: float = 9.8
    arm_length: float = 0.25
    Ix: float = 0.005
    Iy: float = 0.005
    Iz: float = 0.005
    Kftx: float = 0.37
    Kfty: float = 0.37
    Kftz: float = 0.37
    Kfax: float = 5e-4
    Kfay: float = 5e-4
    Kfaz: float = 5e-4

    def __post_init__(self) -> None:
        _check_positive("vehicle", "mass", self.mass, "kg", upper=100.0)
        _check_positive("vehicle", "gravity", self.gravity, "m/s^2", upper=100.0)
        _check_positive("vehicle", "arm_length", self.arm_length, "m", upper=10.0)
        for name in ("Ix", "Iy", "Iz"):
            _check_positive("vehicle", name, getattr(self, name), "kg m^2", upper=100.0)
        for name in ("Kftx", "Kfty", "Kftz"):
            _check_nonnegative("vehicle", name, getattr(self, name), "kg/s", upper=100.0)
        for name in ("Kfax", "Kfay", "Kfaz"):
            _check_nonnegative("vehicle", name, getattr(self, name), "kg m^2/s", upper=100.0)

    @property
    def hover_thrust(self) -> float:
        """m g, N: the thrust that holds a level hover."""
        return self.mass * self.gravity

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any]) -> VehicleParams:
        """Builds parameters from a mapping (for example a parsed TOML table).

        Unknown keys are an error, so a typo never silently falls back to Table I.
        """
        allowed = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(table) - allowed)
        if unknown:
            raise ValueError(
                f"vehicle: unknown parameter {unknown[0]!r}; allowed: {', '.join(sorted(allowed))}"
            )
        return cls(**dict(table))

    @classmethod
    def from_toml(cls, text: str) -> VehicleParams:
        """Parses TOML text; the parameters may sit at top level or under ``[vehicle]``."""
        try:
            doc = tomllib.loads(text)
        except RecursionError:
            raise ValueError("vehicle: TOML nests too deep") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"vehicle: not valid TOML ({exc})") from None
        table = doc.get("vehicle", doc)
        if not isinstance(table, Mapping):
            raise ValueError("vehicle: [vehicle] must be a table")
        return cls.from_mapping(table)

    def to_array(self) -> npt.NDArray[np.float64]:
        """Packs the parameters for the kernels (order: ``P_*`` in :mod:`gcs.core.models`)."""
        return np.array(
            [
                self.mass,
                self.gravity,
                self.arm_length,
                self.Ix,
                self.Iy,
                self.Iz,
                self.Kftx,
                self.Kfty,
                self.Kftz,
                self.Kfax,
                self.Kfay,
                self.Kfaz,
            ],
            dtype=np.float64,
        )


@dataclasses.dataclass(frozen=True, kw_only=True)
class FullModelParams:
    """Rotor and onboard-loop constants of the motor-level model (eqs 1–11).

    Table I gives none of these. The rotor constants are those of the AscTec Hummingbird
    in ETH Zurich's RotorS simulator (``rotors_description/urdf/hummingbird.xacro``):
    motor constant 8.54858e-6 N/(rad/s)^2, moment constant 0.016 m, maximum rotor speed
    838 rad/s. The onboard attitude loop's gains are the natural frequency and damping
    of the identified autopilot (eq 13, roll row) with unit steady-state gain.

    Attributes:
        Kp: Lift coefficient of eq 5, N/(rad/s)^2.
        Kd: Yaw-moment coefficient of eqs 8 and 10, N m/(rad/s)^2.
        omega_min: Lowest rotor speed while armed, rad/s.
        omega_max: Highest rotor speed, rad/s.
        attitude_kp: Attitude loop stiffness, 1/s^2.
        attitude_kd: Attitude loop damping, 1/s.
        yaw_rate_kp: Yaw-rate loop gain, 1/s.
    """

    Kp: float = 8.54858e-6
    Kd: float = 8.54858e-6 * 0.016
    omega_min: float = 50.0
    omega_max: float = 838.0
    attitude_kp: float = 414.53
    attitude_kd: float = 45.83
    yaw_rate_kp: float = 20.0

    def __post_init__(self) -> None:
        _check_positive("full model", "Kp", self.Kp, "N/(rad/s)^2", upper=1.0)
        _check_positive("full model", "Kd", self.Kd, "N m/(rad/s)^2", upper=1.0)
        _check_nonnegative("full model", "omega_min", self.omega_min, "rad/s", upper=1e4)
        _check_positive("full model", "omega_max", self.omega_max, "rad/s", upper=1e4)
        if self.omega_min >= self.omega_max:
            raise ValueError(
                f"full model omega_min must be below omega_max ({self.omega_max:g} rad/s), "
                f"got {self.omega_min:g}"
            )
        _check_positive("full model", "attitude_kp", self.attitude_kp, "1/s^2", upper=1e5)
        _check_positive("full model", "attitude_kd", self.attitude_kd, "1/s", upper=1e4)
        _check_positive("full model", "yaw_rate_kp", self.yaw_rate_kp, "1/s", upper=1e4)

    def to_array(self) -> npt.NDArray[np.float64]:
        """Packs the constants for the compiled kernels."""
        return np.array(
            [
                self.Kp,
                self.Kd,
                self.omega_min,
                self.omega_max,
                self.attitude_kp,
                self.attitude_kd,
                self.yaw_rate_kp,
            ],
            dtype=np.float64,
        )
