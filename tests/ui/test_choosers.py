"""The controller chooser reads a vehicle's catalog defensively (it comes off the bus)."""

from __future__ import annotations

from gcs.ui.choosers import _catalog


def test_catalog_keeps_the_well_formed_entries() -> None:
    config = {
        "controllers": [
            {"name": "smc", "kind": "built-in", "params": []},
            {"name": "pd", "kind": "controller", "params": [{"name": "kp", "kind": "float",
                                                             "default": 4.0}, "junk", {}]},
            {"kind": "controller"},
            "smc-pid",
            {"name": 3},
        ]
    }  # fmt: skip
    got = _catalog(config)
    assert [e["name"] for e in got] == ["smc", "pd"]
    assert got[1]["params"] == [{"name": "kp", "kind": "float", "default": 4.0}]


def test_catalog_of_a_config_without_one_is_empty() -> None:
    assert _catalog(None) == []
    assert _catalog({"controllers": "smc"}) == []
    assert _catalog({}) == []


def test_catalog_reads_the_plant_options_too() -> None:
    config = {"plant_options": [{"name": "gust", "params": []}], "controllers": []}
    assert [e["name"] for e in _catalog(config, "plant_options")] == ["gust"]
    assert _catalog(config) == []
