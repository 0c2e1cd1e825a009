"""`gcs secure init`: the files it writes, their modes, and the rules Zenoh reads."""

from __future__ import annotations

import json
import stat
from pathlib import Path

import pytest
import zenoh
from cryptography import x509

from gcs.bus.session import check_exposure, load_config
from gcs.secure import ROLES, init_lab, role_rules


def _body(path: Path) -> dict[str, object]:
    text = path.read_text()
    return json.loads(text[text.index("{") :])  # type: ignore[no-any-return]


def test_init_writes_one_loadable_config_per_role(tmp_path: Path) -> None:
    configs = init_lab(tmp_path, listen="tls/192.168.1.10:7447")
    assert sorted(configs) == sorted(ROLES)
    for role in ROLES:
        cfg = load_config(tmp_path / f"{role}.json5")
        # Past loopback, yet authenticated: no refusal, no warning.
        assert check_exposure(cfg) == []
        mode = stat.S_IMODE((tmp_path / f"{role}.key").stat().st_mode)
        assert mode == 0o600, f"{role}.key is {oct(mode)}"
    assert stat.S_IMODE((tmp_path / "passwords.txt").stat().st_mode) == 0o600
    controller = _body(tmp_path / "controller.json5")
    assert controller["listen"] == {"endpoints": ["tls/192.168.1.10:7447"]}
    for role in ("operator", "observer", "mocap"):
        body = _body(tmp_path / f"{role}.json5")
        assert body["connect"]["endpoints"] == ["tls/192.168.1.10:7447"]  # type: ignore[index]
        assert body["listen"] == {"endpoints": []}
        assert body["scouting"] == {"multicast": {"enabled": False}, "gossip": {"enabled": False}}
        auth = body["transport"]["auth"]["usrpwd"]  # type: ignore[index]
        assert auth["user"] == role and len(auth["password"]) >= 24
        assert f"{role}:{auth['password']}\n" in (tmp_path / "passwords.txt").read_text()


def test_certificates_name_the_role_and_the_controller_host(tmp_path: Path) -> None:
    init_lab(tmp_path, listen="tls/lab-pc.example:7447")
    ca = x509.load_pem_x509_certificate((tmp_path / "ca.pem").read_bytes())
    for role in ROLES:
        cert = x509.load_pem_x509_certificate((tmp_path / f"{role}.pem").read_bytes())
        cn = cert.subject.get_attributes_for_oid(x509.NameOID.COMMON_NAME)[0].value
        assert cn == role
        assert cert.issuer == ca.subject
        cert.verify_directly_issued_by(ca)
    server = x509.load_pem_x509_certificate((tmp_path / "controller.pem").read_bytes())
    names = server.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "lab-pc.example" in names.get_values_for_type(x509.DNSName)


def test_per_vehicle_operator_rules() -> None:
    rules = {r["id"]: r for r in role_rules(["qd1", "qd2"])}
    assert rules["command"]["key_exprs"] == [
        "gcs/qd1/cmd/*", "gcs/qd1/replay", "gcs/qd2/cmd/*", "gcs/qd2/replay",
    ]  # fmt: skip
    assert rules["feed-mocap"]["key_exprs"] == ["gcs/qd1/mocap", "gcs/qd2/mocap"]
    assert rules["see"]["key_exprs"][0] == "gcs/*/telemetry"  # observers see every vehicle


def test_the_access_control_is_deny_by_default(tmp_path: Path) -> None:
    init_lab(tmp_path)
    acl = _body(tmp_path / "controller.json5")["access_control"]
    assert acl["enabled"] is True and acl["default_permission"] == "deny"  # type: ignore[index]
    policies = {p["id"]: set(p["rules"]) for p in acl["policies"]}  # type: ignore[index]
    assert "command" not in policies["observer"] and "heartbeat" not in policies["observer"]
    assert policies["mocap"] == {"feed-mocap", "mocap-subscriber"}
    zenoh.Config.from_file(str(tmp_path / "controller.json5"))


@pytest.mark.parametrize(
    ("kwargs", "error"),
    [
        ({"listen": "tcp/127.0.0.1:7447"}, "secure: --listen must be a tls/HOST:PORT endpoint"),
        ({"vehicles": ["bad/id"]}, "vehicle id must be 1-32 characters"),
        ({"days": 0}, "secure: days must be an integer in [1, 3650], got 0"),
    ],
)
def test_bad_options_are_one_line(tmp_path: Path, kwargs: dict[str, object], error: str) -> None:
    with pytest.raises(ValueError) as info:
        init_lab(tmp_path, **kwargs)  # type: ignore[arg-type]
    assert str(info.value).startswith(error)


def test_an_existing_lab_is_kept_unless_forced(tmp_path: Path) -> None:
    init_lab(tmp_path)
    before = (tmp_path / "passwords.txt").read_text()
    with pytest.raises(ValueError, match="already holds a lab; pass --force"):
        init_lab(tmp_path)
    init_lab(tmp_path, force=True)
    assert (tmp_path / "passwords.txt").read_text() != before
