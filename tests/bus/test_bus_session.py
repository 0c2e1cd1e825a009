"""Zenoh configuration: defaults, validation, files."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest
import zenoh

from gcs.bus import session as bus_session
from gcs.bus.session import (
    BusError,
    check_endpoint,
    check_exposure,
    default_config,
    free_tcp_port,
    load_config,
    open_session,
)


def _get(cfg: object, key: str) -> object:
    return json.loads(cfg.get_json(key))  # type: ignore[attr-defined]


def test_default_keeps_everything_local() -> None:
    cfg = default_config()
    assert _get(cfg, "mode") == "peer"
    assert _get(cfg, "scouting/multicast/enabled") is False
    assert _get(cfg, "scouting/gossip/enabled") is True
    assert _get(cfg, "listen/endpoints") == []
    assert _get(cfg, "connect/endpoints") == []
    assert _get(cfg, "transport/link/tx/lease") == 1000


def test_explicit_endpoints_and_mode() -> None:
    cfg = default_config(
        listen=["tcp/127.0.0.1:7447", "udp/[::1]:7448"],
        connect=["tcp/router.lab:7447", "quic/10.0.0.2:7447", "tls/host-1.example.org:443"],
        mode="router",
        lease_s=2.5,
    )
    assert _get(cfg, "mode") == "router"
    assert _get(cfg, "listen/endpoints") == ["tcp/127.0.0.1:7447", "udp/[::1]:7448"]
    assert _get(cfg, "connect/endpoints")[0] == "tcp/router.lab:7447"  # type: ignore[index]
    assert _get(cfg, "transport/link/tx/lease") == 2500


@pytest.mark.parametrize(
    "good",
    [
        "tcp/127.0.0.1:7447",
        "tcp/[fe80::1%eth0]:7447",
        "tcp/localhost:1",
        "udp/224.0.0.224:7446",
        "tcp/192.168.1.5:7447#iface=eth0",
        "tls/h:7447?prio=1-7",
    ],
)
def test_endpoint_forms_accepted(good: str) -> None:
    assert check_endpoint(good) == good


@pytest.mark.parametrize(
    "bad",
    [
        "127.0.0.1:7447",
        "tcp/127.0.0.1",
        "tcp/:7447",
        "ws/host:80",
        "tcp/host:65536",
        "tcp/host:0",
        "tcp/host:port",
        "tcp/ho st:1",
        "",
    ],
)
def test_bad_connect_endpoint_is_named(bad: str) -> None:
    with pytest.raises(ValueError, match=r"^zenoh connect endpoint must look like tcp/HOST:PORT"):
        default_config(connect=[bad])
    with pytest.raises(ValueError, match=repr(bad).replace("[", r"\[").replace("?", r"\?")):
        default_config(connect=[bad])


def test_listen_port_zero_means_any_port() -> None:
    default_config(listen=["tcp/127.0.0.1:0"])
    with pytest.raises(ValueError, match=r"^zenoh listen endpoint"):
        default_config(listen=["tcp/127.0.0.1:99999"])


def test_single_string_instead_of_list() -> None:
    with pytest.raises(ValueError, match="lists of endpoints"):
        default_config(connect="tcp/127.0.0.1:7447")


def test_bad_mode_and_client_rules() -> None:
    with pytest.raises(ValueError, match=r"^zenoh mode must be one of peer, client, router"):
        default_config(mode="hub")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="client needs at least one connect endpoint"):
        default_config(mode="client")
    with pytest.raises(ValueError, match="listen endpoints need mode peer or router"):
        default_config(mode="client", listen=["tcp/127.0.0.1:7447"], connect=["tcp/h:1"])
    cfg = default_config(mode="client", connect=["tcp/127.0.0.1:7447"])
    assert _get(cfg, "mode") == "client"


@pytest.mark.parametrize("lease", [0.0, 0.05, 61.0, float("nan"), float("inf"), True, "1"])
def test_lease_range(lease: object) -> None:
    with pytest.raises(ValueError, match=r"^zenoh lease_s must be a number in \[0.1, 60\] s"):
        default_config(lease_s=lease)  # type: ignore[arg-type]


def test_load_config_file(tmp_path: Path) -> None:
    path = tmp_path / "lan.json5"
    path.write_text(
        '{ mode: "peer", // comment\n  connect: { endpoints: ["tcp/192.168.1.10:7447"] },\n'
        "  scouting: { multicast: { enabled: false } } }\n"
    )
    cfg = load_config(path)
    assert _get(cfg, "connect/endpoints") == ["tcp/192.168.1.10:7447"]


def test_load_config_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"^zenoh config '.*nope\.json5': no such file$"):
        load_config(tmp_path / "nope.json5")
    with pytest.raises(ValueError, match="no such file"):
        load_config(tmp_path)  # a directory


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("{mode: peer,,,", "line 1 col 8"),
        ("{mode: 'peerz'}", "unknown variant `peerz`"),
        ("{foo: 1}", "unknown field `foo`"),
        ('{connect: {endpoints: ["bogus"]}}', "bogus"),
    ],
)
def test_load_config_invalid_is_one_line(tmp_path: Path, text: str, needle: str) -> None:
    path = tmp_path / "bad.json5"
    path.write_text(text)
    with pytest.raises(ValueError) as info:
        load_config(path)
    message = str(info.value)
    assert message.startswith(f"zenoh config {str(path)!r}: ")
    assert needle in message
    assert "\n" not in message
    assert ".rs:" not in message


def test_load_config_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "bin.json5"
    path.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ValueError, match="cannot read it"):
        load_config(path)


def test_free_tcp_port_is_bindable() -> None:
    port = free_tcp_port()
    assert 1024 <= port <= 65535
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", port))


def test_busy_port_is_a_one_line_bus_error() -> None:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        port = sock.getsockname()[1]
        with pytest.raises(BusError) as info:
            open_session(default_config(listen=[f"tcp/127.0.0.1:{port}"])).close()  # type: ignore[no-untyped-call]
    message = str(info.value)
    assert message.startswith("zenoh: cannot open a session: ")
    assert "Address already in use" in message
    assert "\n" not in message and ".rs:" not in message


def test_session_scope_closes(monkeypatch: pytest.MonkeyPatch) -> None:
    closed: list[bool] = []

    class FakeSession:
        def close(self) -> None:
            closed.append(True)

    monkeypatch.setattr(zenoh, "open", lambda cfg: FakeSession())
    with pytest.raises(RuntimeError, match="boom"), bus_session.session_scope(default_config()):
        raise RuntimeError("boom")
    assert closed == [True]


# ---- exposure: past loopback needs authentication ----------------------------------------


@pytest.mark.parametrize(
    ("listen", "connect"),
    [
        (["tcp/127.0.0.1:7447"], []),
        (["tcp/[::1]:7447"], ["tcp/localhost:7448"]),
        ([], ["tcp/127.0.0.5:7447"]),
    ],
)
def test_loopback_needs_no_authentication(listen: list[str], connect: list[str]) -> None:
    assert check_exposure(default_config(listen=listen, connect=connect)) == []


@pytest.mark.parametrize(
    ("listen", "connect", "where"),
    [
        (["tcp/0.0.0.0:7447"], [], "listen endpoint tcp/0.0.0.0:7447"),
        (["tcp/192.168.1.10:7447"], [], "listen endpoint tcp/192.168.1.10:7447"),
        ([], ["tcp/lab-pc:7447"], "connect endpoint tcp/lab-pc:7447"),
        ([], ["tls/192.168.1.10:7447"], "connect endpoint tls/192.168.1.10:7447"),
    ],
)
def test_past_loopback_without_authentication_is_refused(
    listen: list[str], connect: list[str], where: str
) -> None:
    cfg = default_config(listen=listen, connect=connect)
    with pytest.raises(ValueError) as info:
        check_exposure(cfg)
    assert str(info.value) == (
        f"zenoh: {where} reaches past loopback and the bus has no authentication: set it up "
        "with `gcs secure init DIR` and --zenoh DIR/ROLE.json5, or pass --insecure to allow "
        "it anyway"
    )
    warnings = check_exposure(cfg, insecure=True)
    assert warnings[0].startswith(f"warning: --insecure: {where} is open with no authentication")


def test_every_interface_warns_even_with_authentication() -> None:
    cfg = default_config(listen=["tcp/0.0.0.0:7447"])
    cfg.insert_json5("transport/auth/usrpwd/dictionary_file", '"/tmp/passwords.txt"')
    assert check_exposure(cfg) == [
        "warning: zenoh listens on every interface (tcp/0.0.0.0:7447): anyone who can reach "
        "this machine can connect; give the address of one interface to narrow it"
    ]


def test_a_file_with_zenohs_defaults_is_exposed() -> None:
    # Zenoh's own defaults: a peer listens on tcp/[::]:0 and scouts by multicast.
    with pytest.raises(ValueError, match=r"^zenoh: listen endpoint tcp/\[::\]:0 reaches"):
        check_exposure(zenoh.Config())
    cfg = zenoh.Config.from_json5('{mode: "client", connect: {endpoints: ["tcp/127.0.0.1:7447"]}}')
    with pytest.raises(ValueError, match=r"^zenoh: multicast scouting reaches past loopback"):
        check_exposure(cfg)


def test_open_session_refuses_before_opening() -> None:
    lines: list[str] = []
    with pytest.raises(ValueError, match="--insecure"):
        open_session(default_config(connect=["tcp/192.0.2.1:7447"]), warn=lines.append)
    assert lines == []
