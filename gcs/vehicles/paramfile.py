"""The autopilot parameters this product needs, as the files the autopilots' own tools load.

``gcs vehicle params`` writes them: QGroundControl's ``.params`` for PX4 (one tab-separated
line per parameter: vehicle id, component id, name, value, MAV_PARAM_TYPE) and ArduPilot's
``.parm`` (``NAME VALUE``, as MAVProxy's ``param load`` and Mission Planner read it).

The values come from the code, never from a second table: the preflight requirements of
each :class:`~gcs.vehicles._mav.AutopilotProfile` (what the controller checks and sets
before it arms), plus the settings docs/hardware.md advises and the controller leaves to
the operator (what PX4 does when our stream stops; ArduPilot's arming checks), and, with
``fuse_mocap``, the estimator settings that make the autopilot fuse the mocap the
controller forwards.
"""

from __future__ import annotations

import dataclasses

from gcs.vehicles._mav import (
    MAV_PARAM_TYPE_INT32,
    MAV_PARAM_TYPE_REAL32,
    AutopilotKind,
    ParamRequirement,
    profile,
)

__all__ = ["ParamEntry", "format_ardupilot_parm", "format_qgc_params", "parameter_set"]


@dataclasses.dataclass(frozen=True)
class ParamEntry:
    """One line of a parameter file.

    Attributes:
        name: Parameter id (at most 16 characters).
        value: The value to load.
        param_type: MAV_PARAM_TYPE (6 INT32, 9 REAL32).
        why: One line for the operator (a comment in the file).
        checked: Whether the controller checks it before arming (else advised only).
    """

    name: str
    value: float
    param_type: int
    why: str
    checked: bool


def _from_requirement(req: ParamRequirement) -> ParamEntry:
    # A bit requirement loads the bits on a default of 0; the controller ORs them into
    # whatever the vehicle holds, so a file never needs more than that.
    if req.kind == "int":
        return ParamEntry(req.name, float(req.bits), MAV_PARAM_TYPE_INT32, req.why, True)
    return ParamEntry(req.name, req.value, MAV_PARAM_TYPE_REAL32, req.why, True)


def _int(name: str, value: int, why: str) -> ParamEntry:
    return ParamEntry(name, float(value), MAV_PARAM_TYPE_INT32, why, False)


# Advised in docs/hardware.md, not checked before arming (the operator's choice).
_ADVISED: dict[AutopilotKind, tuple[ParamEntry, ...]] = {
    "px4": (
        _int("COM_OBL_RC_ACT", 4, "offboard-loss action: 4 Land (no position estimate needed)"),
    ),
    # ArduPilot 4.7 replaced ARMING_CHECK by ARMING_SKIPCHK; a .parm line of a name the
    # firmware does not have is ignored, so the file carries both.
    "ardupilot": (
        _int("ARMING_CHECK", 1, "all arming checks on (4.6 and older)"),
        _int("ARMING_SKIPCHK", 0, "skip no arming check (4.7 and newer)"),
    ),
}

# The autopilot's estimator fuses the mocap the controller forwards (--forward-mocap).
_FUSE_MOCAP: dict[AutopilotKind, tuple[ParamEntry, ...]] = {
    "px4": (
        _int("EKF2_EV_CTRL", 11, "external vision: horizontal and vertical position, yaw"),
        _int("EKF2_HGT_REF", 3, "height reference: vision"),
    ),
    "ardupilot": (
        _int("VISO_TYPE", 1, "visual odometry over MAVLink"),
        _int("EK3_SRC1_POSXY", 6, "horizontal position: ExternalNav"),
        _int("EK3_SRC1_POSZ", 6, "height: ExternalNav"),
        _int("EK3_SRC1_VELXY", 0, "horizontal velocity: none (the poses carry no velocity)"),
        _int("EK3_SRC1_VELZ", 0, "vertical velocity: none"),
        _int("EK3_SRC1_YAW", 6, "yaw: ExternalNav"),
    ),
}


def parameter_set(autopilot: str, *, fuse_mocap: bool = False) -> tuple[ParamEntry, ...]:
    """The parameters the product needs on ``autopilot`` (``px4`` or ``ardupilot``).

    Args:
        autopilot: ``px4`` or ``ardupilot``.
        fuse_mocap: Add the estimator settings for ``--forward-mocap``.

    Raises:
        ValueError: An unknown autopilot.
    """
    prof = profile(autopilot)
    entries = tuple(_from_requirement(r) for r in prof.params) + _ADVISED[prof.kind]
    if fuse_mocap:
        entries += _FUSE_MOCAP[prof.kind]
    return entries


def _number(entry: ParamEntry) -> str:
    if entry.param_type == MAV_PARAM_TYPE_INT32:
        return str(int(entry.value))
    return f"{entry.value:g}"


def _tag(entry: ParamEntry) -> str:
    return "checked before arming" if entry.checked else "advised"


def format_qgc_params(
    entries: tuple[ParamEntry, ...], *, system_id: int = 1, component_id: int = 1
) -> str:
    """QGroundControl's ``.params`` text (Parameters, Tools, Load from file).

    Args:
        entries: What to write.
        system_id: The vehicle's MAVLink system id (QGC loads a file for that vehicle).
        component_id: Its autopilot's component id.
    """
    lines = [
        f"# Onboard parameters for Vehicle {system_id}",
        "#",
        "# Stack: PX4 Pro",
        "# Written by gcs vehicle params (smc-gcs): only what the controller needs",
        "#",
        "# Vehicle-Id Component-Id Name Value Type",
    ]
    for e in entries:
        # QGC skips every line that starts with '#'.
        lines.append(f"# {e.name}: {e.why} ({_tag(e)})")
        lines.append(f"{system_id}\t{component_id}\t{e.name}\t{_number(e)}\t{e.param_type}")
    return "\n".join(lines) + "\n"


def format_ardupilot_parm(entries: tuple[ParamEntry, ...]) -> str:
    """ArduPilot's ``.parm`` text (MAVProxy ``param load``, Mission Planner, ``--defaults``)."""
    lines = ["# ArduPilot parameters written by gcs vehicle params (smc-gcs)"]
    for e in entries:
        lines.append(f"# {e.why} ({_tag(e)})")
        lines.append(f"{e.name} {_number(e)}")
    return "\n".join(lines) + "\n"
