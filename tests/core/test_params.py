from __future__ import annotations

import math

import pytest

from gcs.core.params import FullModelParams, VehicleParams


def test_table_i_defaults() -> None:
    p = VehicleParams()
    assert (p.mass, p.gravity, p.arm_length) == (0.5, 9.8, 0.25)
    assert (p.Ix, p.Iy, p.Iz) == (0.005, 0.005, 0.005)
    assert (p.Kftx, p.Kfty, p.Kftz) == (0.37, 0.37, 0.37)
    assert (p.Kfax, p.Kfay, p.Kfaz) == (5e-4, 5e-4, 5e-4)
    assert p.hover_thrust == pytest.approx(4.9)


@pytest.mark.parametrize(
    ("field", "value", "needle"),
    [
        ("mass", -0.5, "vehicle mass must be in (0, 100] kg"),
        ("mass", 0.0, "vehicle mass"),
        ("Ix", 0.0, "vehicle Ix must be in (0, 100] kg m^2"),
        ("Kftx", -1.0, "vehicle Kftx must be in [0, 100]"),
        ("gravity", math.nan, "vehicle gravity"),
        ("mass", "heavy", "vehicle mass must be a number"),
    ],
)
def test_bad_parameters_name_the_field(field: str, value: object, needle: str) -> None:
    with pytest.raises(ValueError, match=None) as info:
        VehicleParams(**{field: value})  # type: ignore[arg-type]
    assert needle in str(info.value)


def test_from_toml() -> None:
    p = VehicleParams.from_toml("[vehicle]\nmass = 0.7\nIz = 0.01\n")
    assert p.mass == 0.7 and p.Iz == 0.01 and p.Ix == 0.005
    assert VehicleParams.from_toml("mass = 0.6").mass == 0.6


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[vehicle]\nmas = 0.7\n", "unknown parameter 'mas'"),
        ("mass = = 1", "not valid TOML"),
        ("[vehicle]\nmass = -1\n", "vehicle mass"),
    ],
)
def test_from_toml_errors(text: str, needle: str) -> None:
    with pytest.raises(ValueError) as info:
        VehicleParams.from_toml(text)
    assert needle in str(info.value)


def test_full_model_params_validate() -> None:
    with pytest.raises(ValueError, match="omega_min must be below omega_max"):
        FullModelParams(omega_min=900.0)
    with pytest.raises(ValueError, match="Kp"):
        FullModelParams(Kp=0.0)
