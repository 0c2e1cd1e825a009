"""The forwarder's filter (:func:`gcs.vehicles.forward.decide`), hand-derived cases and a
property, and the flags' one-line errors."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.cli import main
from gcs.vehicles import _mav
from gcs.vehicles.forward import check_allow, decide

ARM = _mav.MAV_CMD_COMPONENT_ARM_DISARM
MODE = _mav.MAV_CMD_DO_SET_MODE


@pytest.mark.parametrize(
    ("kind", "command", "param1", "in_control", "passes", "reason"),
    [
        ("COMMAND_LONG", ARM, 0.0, True, True, "disarm"),
        ("COMMAND_INT", ARM, 0.0, True, True, "disarm"),
        ("COMMAND_LONG", ARM, 1.0, True, False, "the controller is in control"),
        ("COMMAND_LONG", ARM, 1.0, False, True, "the controller is not in control"),
        ("COMMAND_LONG", 185, 1.0, True, True, "flight termination"),
        ("COMMAND_LONG", MODE, 1.0, True, False, "the controller is in control"),
        ("COMMAND_LONG", _mav.MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, False, False,
         "message rates are the controller's"),
        ("REQUEST_DATA_STREAM", None, 0.0, False, False, "message rates are the controller's"),
        ("PARAM_REQUEST_READ", None, 0.0, True, True, "read-only"),
        ("PARAM_REQUEST_LIST", None, 0.0, True, True, "read-only"),
        ("PARAM_SET", None, 0.0, True, False, "the controller is in control"),
        ("SET_MODE", None, 0.0, True, False, "the controller is in control"),
        ("HEARTBEAT", None, 0.0, True, False, "the controller is in control"),
        ("HEARTBEAT", None, 0.0, False, True, "the controller is not in control"),
    ],
)  # fmt: skip
def test_decide(
    kind: str, command: int | None, param1: float, in_control: bool, passes: bool, reason: str
) -> None:
    verdict = decide(kind, command=command, param1=param1, in_control=in_control)
    assert (verdict.passes, verdict.reason) == (passes, reason)


def test_the_allow_list_lets_a_type_or_a_command_through() -> None:
    allow = check_allow(["PARAM_SET", "MAV_CMD_DO_SET_MODE"])
    assert decide("PARAM_SET", in_control=True, allow=allow).passes
    mode = decide(
        "COMMAND_LONG",
        command=_mav.MAV_CMD_DO_SET_MODE,
        param1=1.0,
        in_control=True,
        allow=allow,
        command_name="MAV_CMD_DO_SET_MODE",
    )
    assert mode.passes and mode.reason == "allowed"
    assert not decide("SET_MODE", in_control=True, allow=allow).passes


@given(
    kind=st.sampled_from(["COMMAND_LONG", "COMMAND_INT"]),
    param2=st.floats(allow_nan=False),
    in_control=st.booleans(),
    allow=st.sets(st.sampled_from(["PARAM_SET", "SET_MODE", "MAV_CMD_DO_SET_MODE"])),
)
def test_a_disarm_always_passes(
    kind: str, param2: float, in_control: bool, allow: set[str]
) -> None:
    """Whatever the state and the allow-list: QGC's kill switch must work."""
    verdict = decide(kind, command=ARM, param1=0.0, in_control=in_control, allow=frozenset(allow))
    assert verdict.passes


@pytest.mark.parametrize(
    ("argv", "word"),
    [
        (["--mavlink-forward", "udpout:127.0.0.1:14550"], "--mavlink"),
        (["--plant", "mavlink", "--mavlink", "udpout:127.0.0.1:1", "--mavlink-forward", "qgc"],
         "--mavlink-forward"),
        (["--plant", "mavlink", "--mavlink", "udpout:127.0.0.1:1", "--mavlink-forward",
          "udpout:127.0.0.1:0"], "port"),
        (["--plant", "mavlink", "--mavlink", "udpout:127.0.0.1:1", "--mavlink-forward",
          "udpout:127.0.0.1:14550", "--mavlink-forward-allow", "ARM_EVERYTHING"],
         "--mavlink-forward-allow"),
    ],
)  # fmt: skip
def test_bad_forward_flags_are_one_line(
    argv: list[str], word: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["controller", "--vehicle", "a", "--no-bus", *argv]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and word in err, err
