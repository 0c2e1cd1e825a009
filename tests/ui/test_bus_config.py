"""The UI's bus client asks again for a config it could not get the first time."""

from __future__ import annotations

import threading
import time
from typing import Any

from gcs.bus import keys
from gcs.bus.messages import Config, encode
from gcs.bus.session import default_config, free_tcp_port, open_session
from gcs.ui._bus import CONFIG_RETRY_S, BusClient


def test_a_config_queryable_declared_after_the_vehicle_appears_is_fetched() -> None:
    # The UI asks on a vehicle's first sample, which can come before the config queryable
    # is routed to it (here: declared late). A UI that asked only once got nothing, and
    # its panels waited for a config forever.
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    vehicle = ui = None
    bus: BusClient | None = None
    asked = threading.Event()
    try:
        vehicle = open_session(default_config(listen=[endpoint]))
        token = vehicle.liveliness().declare_token(keys.alive("late1"))
        ui = open_session(default_config(connect=[endpoint]))
        bus = BusClient(ui, operator="tester")
        deadline = time.monotonic() + 10.0
        while "late1" not in bus.vehicles and time.monotonic() < deadline:
            time.sleep(0.05)
        feed = bus.vehicles["late1"]
        time.sleep(0.5)  # the first ask has found no queryable
        assert feed.config is None

        def reply(query: Any) -> None:
            asked.set()
            query.reply(query.key_expr, encode(Config(vehicle="late1", rate_hz=120.0)))

        queryable = vehicle.declare_queryable(keys.config("late1"), reply)
        deadline = time.monotonic() + 3 * CONFIG_RETRY_S + 5.0
        while feed.config is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert asked.is_set()
        assert feed.config is not None and feed.config["vehicle"] == "late1"

        # Once it has one, it stops asking.
        asked.clear()
        time.sleep(CONFIG_RETRY_S + 1.0)
        assert not asked.is_set()
        queryable.undeclare()
        token.undeclare()
    finally:
        if bus is not None:
            bus.close()
        for session in (ui, vehicle):
            if session is not None:
                session.close()
