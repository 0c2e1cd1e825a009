"""Command-line options shared by ``gcs sim`` and ``gcs controller``.

Both fly the same core with the same simulated plant, so they take the controller, the
mocap noise, the wind and the scenario knobs under the same names and with the same checks.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import TYPE_CHECKING, Any

from gcs._cliutil import (
    UsageError,
    finite_float,
    flag_range,
    read_text,
    resolve_preset,
    vector3,
    whole,
)

if TYPE_CHECKING:
    from gcs.core.estimator import MocapNoise
    from gcs.sim.scenarios import TrajectoryArgs
    from gcs.sim.settings import ControllerSettings

__all__ = [
    "add_controller_arguments",
    "add_sim_arguments",
    "add_trajectory_arguments",
    "check_feasible",
    "mocap_from_args",
    "plant_from_args",
    "settings_from_args",
    "trajectory_args",
]


def add_controller_arguments(p: argparse.ArgumentParser) -> None:
    """``--controller``, ``--set NAME=VALUE`` (repeatable) and ``--gains FILE.toml``."""
    # Not argparse choices: a controller plugin's name is known only once plugins load.
    p.add_argument(
        "--controller",
        default="smc",
        metavar="NAME",
        help="smc, smc-pid, pid, smc-i[-pid], stsmc[-pid], smc-adaptive[-pid] or a plugin's",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a gain (lambda_x ... epsilon, kp_xy ...), an option (xy_drag, z_drag, "
        "tilt_max_deg, thrust_min, thrust_max) or a chosen plugin's parameter",
    )
    p.add_argument(
        "--gains",
        metavar="FILE.toml",
        help="gains and options from TOML, or a shipped preset by name (px4-sih)",
    )


def add_sim_arguments(p: argparse.ArgumentParser) -> None:
    """The simulated mocap's noise, latency and dropouts, the seed and the wind."""
    p.add_argument("--noise-mm", type=finite_float, default=0.3, help="position noise σ, mm")
    p.add_argument("--noise-mrad", type=finite_float, default=0.3, help="angle noise σ, mrad")
    p.add_argument("--seed", type=whole(0, 2**63 - 1), default=0)
    p.add_argument("--latency-ticks", type=whole(0, 120), default=0)
    p.add_argument("--dropout", type=finite_float, default=0.0, help="mocap drop probability")
    p.add_argument(
        "--wind",
        type=vector3,
        default=(0.0, 0.0, 0.0),
        metavar="X,Y,Z",
        help="constant world-frame force, N",
    )


def add_trajectory_arguments(p: argparse.ArgumentParser) -> None:
    """The knobs of the named scenarios (``--duration``, ``--radius`` …)."""
    p.add_argument("--duration", type=finite_float, help="run length, s")
    p.add_argument("--radius", type=finite_float, default=0.5, help="circle radius, m")
    p.add_argument("--period", type=finite_float, default=10.0, help="time per lap, s")
    p.add_argument("--height", type=finite_float, default=1.0, help="hover height, m")
    p.add_argument("--laps", type=whole(1, 1000), default=3)
    p.add_argument("--step-x", type=finite_float, default=0.5, help="step offset, m")
    p.add_argument("--step-y", type=finite_float, default=0.5, help="step offset, m")
    p.add_argument("--step-z", type=finite_float, default=0.0, help="step offset, m")


def check_feasible(trajectory: Any, tilt_max_deg: float, *, force: bool) -> None:
    """Refuses a reference the vehicle cannot fly (speed, acceleration, implied tilt)."""
    from gcs.core.trajectories import check_feasibility

    violations = check_feasibility(trajectory, tilt_max_rad=math.radians(tilt_max_deg))
    if not violations:
        return
    if not force:
        raise UsageError(f"infeasible trajectory: {violations[0].message} (--force flies it)")
    for v in violations[:3]:
        print(f"gcs: warning: {v.message}", file=sys.stderr)


def settings_from_args(args: Any) -> ControllerSettings:
    """Table I, then ``--gains``, then every ``--set``, each validated."""
    from gcs.sim.settings import ControllerSettings, parse_assignments, settings_from_toml

    settings = ControllerSettings()
    if args.gains:
        text = read_text(resolve_preset(args.gains, "gains"), "--gains")
        settings = settings_from_toml(text)
    return settings.apply(parse_assignments(args.set))


def mocap_from_args(args: Any) -> MocapNoise:
    """The simulated mocap, with each flag's range named in its error (and the wind checked)."""
    from gcs.core.estimator import MocapNoise
    from gcs.sim.plant import parse_wind

    flag_range("--noise-mm", args.noise_mm, 0.0, 1000.0, "mm")
    flag_range("--noise-mrad", args.noise_mrad, 0.0, 1000.0, "mrad")
    flag_range("--dropout", args.dropout, 0.0, 0.9, "")
    parse_wind(args.wind)
    return MocapNoise(
        position_mm=args.noise_mm,
        angle_mrad=args.noise_mrad,
        latency_ticks=args.latency_ticks,
        dropout=args.dropout,
    )


def plant_from_args(args: Any) -> tuple[Any, Any]:
    """(plant model name, vehicle model or None) from ``--plant`` and ``--model FILE``:
    a model file flies the identified plant, so it goes with no other ``--plant``."""
    plant = args.plant
    if not getattr(args, "model", None):
        return plant or "autopilot", None
    from gcs.core.vehicle_model import VehicleModel

    if plant not in (None, "identified"):
        raise UsageError(f"--model flies the identified plant; drop --plant {plant}")
    try:
        model = VehicleModel.from_toml(read_text(resolve_preset(args.model, "model"), "--model"))
    except ValueError as exc:
        raise UsageError(f"--model {args.model!r}: {exc}") from None
    return "identified", model


def trajectory_args(args: Any) -> TrajectoryArgs:
    """The scenario knobs, with ``--height`` and ``--duration`` checked."""
    from gcs.sim.scenarios import TrajectoryArgs

    flag_range("--height", args.height, 0.0, 1000.0, "m (z is up; the ground is z = 0)")
    if args.duration is not None and not 0.0 < args.duration <= 86400.0:
        raise UsageError(f"--duration must be in (0, 86400] s, got {args.duration:g}")
    return TrajectoryArgs(
        duration=args.duration,
        radius=args.radius,
        period=args.period,
        height=args.height,
        laps=args.laps,
        step=(args.step_x, args.step_y, args.step_z),
    )
