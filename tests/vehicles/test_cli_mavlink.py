"""Bad input to the MAVLink flags and to ``gcs vehicle-emulator``: one line naming the field,
exit 2, no traceback."""

from __future__ import annotations

import socket

import pytest

from gcs.cli import main


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["controller", "--vehicle", "a", "--plant", "mavlink"], ["--mavlink"]),
        (["controller", "--vehicle", "a", "--plant", "mavlink", "--mavlink", "nowhere"],
         ["--mavlink", "udpout"]),
        (["controller", "--vehicle", "a", "--plant", "mavlink", "--mavlink", "udpout:h:99999"],
         ["--mavlink", "port"]),
        (["controller", "--vehicle", "a", "--mavlink", "udpout:127.0.0.1:1", "--hover-throttle",
          "1.5"], ["--hover-throttle"]),
        (["controller", "--vehicle", "a", "--plant", "mavlink", "--mavlink", "udpout:h:1",
          "--mocap", "sim"], ["--mocap"]),
        (["controller", "--vehicle", "a", "--autopilot", "betaflight"], ["autopilot"]),
        (["controller", "--vehicle", "a", "--sysid", "0"], ["sysid"]),
        (["controller", "--vehicle", "a", "--heartbeat-timeout", "0"], ["--heartbeat-timeout"]),
        (["controller", "--vehicle", "a", "--mocap-hold", "1", "--mocap-descent", "0.5"],
         ["--mocap-descent"]),
        (["controller", "--vehicle", "a", "--attitude-sign", "upside"], ["attitude-sign"]),
        (["vehicle-emulator"], ["--listen"]),
        (["vehicle-emulator", "--listen", "bogus"], ["--listen"]),
        (["vehicle-emulator", "--listen", "udpin:127.0.0.1:1", "--rate", "0"], ["--rate"]),
        (["vehicle-emulator", "--listen", "udpin:127.0.0.1:1", "--hover-throttle", "0"],
         ["--hover-throttle"]),
        (["vehicle-emulator", "--listen", "udpin:127.0.0.1:1", "--wind", "1"], ["wind"]),
    ],
)  # fmt: skip
def test_bad_mavlink_input_is_one_line(
    argv: list[str], words: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    status = main(argv)
    err = capsys.readouterr().err
    assert status == 2
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    for word in words:
        assert word in err, err


def test_a_busy_emulator_port_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.2", 0))
        port = s.getsockname()[1]
        status = main(["vehicle-emulator", "--listen", f"udpin:127.0.0.9:{port}x"])
    err = capsys.readouterr().err
    assert status == 2 and len(err.splitlines()) == 1, err
