"""``gcs mocap``: a motion-capture bridge from libmotioncapture to ``gcs/VEHICLE/mocap``.

What libmotioncapture's Python API (PyPI ``motioncapture`` 1.1) gives, as found here:

- ``motioncapture.connect(type, cfg)`` with ``cfg`` a dict of strings: ``hostname`` for
  vicon, optitrack, qualisys, vrpn, …; for ``mock``: ``rigid_bodies`` as
  ``"name(x,y,z,qw,qx,qy,qz);…"`` and ``frequency`` (Hz). Connecting to an absent Vicon
  server blocks; an unknown type raises ``RuntimeError``.
- ``waitForNextFrame()`` blocks until the next frame (the mock sleeps ``int(1000/f)`` ms,
  so 240 Hz gives 4 ms frames, 250 Hz).
- ``rigidBodies``: a dict name → ``RigidBody`` with ``position`` (numpy array, the
  system's unit) and ``rotation`` (``Quaternion`` with ``w, x, y, z``). A body that is not
  tracked in a frame is absent from it.
- No capture time and no latency estimate are exposed in 1.1: every pose is stamped with
  its arrival (wall clock), and the latency reported is the bridge's own, from a frame's
  arrival to its last pose on the bus.
- ``optitrack`` is libmotioncapture's own NatNet client (not NaturalPoint's SDK): it sends
  NAT_CONNECT and NAT_REQUEST_MODELDEF to the command port (``port_command``, 1510), takes
  the NatNet version, data port and multicast group from the server info, and binds the
  data port on every interface, joining the group on ``interface_ip`` when Motive
  multicasts. ``hostname`` must be a numeric address. ``connect`` holds the GIL and waits
  for the server's answer with no time limit. A body whose "tracking valid" flag is clear
  is left out of ``rigidBodies``, as is one missing from the frame.
- The mock's bodies never move: ``--system sim-mock`` is ours, a body hovering or flying a
  slow circle at a chosen rate, without libmotioncapture.

A body missing from a frame is not published (the Pose has no validity flag and the
controller refuses unknown fields): the controller's mocap-stale failsafe takes over, and the
status counts it. A pose is never repeated.
"""

from __future__ import annotations

import dataclasses
import json
import math
import socket
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from typing import Any

from gcs.bus import keys
from gcs.bus.messages import Pose, encode
from gcs.mocap._convention import BodyOffset, Convention, Health, circle_pose, to_project

__all__ = ["SYSTEMS", "Bridge", "BridgeConfig", "Frame", "libmotioncapture_frames", "sim_frames"]

SYSTEMS: dict[str, Convention] = {
    "vicon": Convention(axes="z-up", unit="m"),
    "optitrack": Convention(axes="y-up", unit="m"),
    "qualisys": Convention(axes="z-up", unit="m"),
    "vrpn": Convention(axes="z-up", unit="m"),
    "motionanalysis": Convention(axes="z-up", unit="m"),
    "nokov": Convention(axes="z-up", unit="m"),
    "mock": Convention(axes="z-up", unit="m"),
    "sim-mock": Convention(axes="z-up", unit="m"),
}
"""Each system's default frame as libmotioncapture hands it over (overridable in the TOML)."""

Raw = tuple[tuple[float, float, float], tuple[float, float, float, float]]


@dataclasses.dataclass(frozen=True)
class Frame:
    """One frame: when it arrived and the bodies in it (in the system's own frame)."""

    arrival_ns: int
    wall_ns: int
    bodies: Mapping[str, Raw]


@dataclasses.dataclass(frozen=True, kw_only=True)
class BridgeConfig:
    """What ``gcs mocap`` runs with.

    Attributes:
        system: A libmotioncapture type or ``sim-mock``.
        host: The system's host name or address.
        port: The system's port, where libmotioncapture takes one (optitrack: NatNet
            command port, default 1510; qualisys: 22222), or None for its default.
        interface: optitrack with multicast: the local IPv4 address whose interface joins
            Motive's group (None: any, which the kernel may put on another interface).
        bodies: Rigid body name → vehicle id.
        convention: The system's frame.
        offsets: Rigid body name → offset of the vehicle's centre.
        bridge_id: The ``source`` of every pose (``--mocap-bridge`` of the controller).
        rate_hz: The mock and sim-mock frame rate, Hz.
        radius: sim-mock circle radius, m (0: hover).
        period: sim-mock lap time, s.
        center: sim-mock centre, m.
    """

    system: str
    host: str = "localhost"
    port: int | None = None
    interface: str | None = None
    bodies: Mapping[str, str]
    convention: Convention
    offsets: Mapping[str, BodyOffset] = dataclasses.field(default_factory=dict)
    bridge_id: str = "mocap-1"
    rate_hz: float = 120.0
    radius: float = 0.0
    period: float = 20.0
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)


def libmotioncapture_frames(config: BridgeConfig) -> Iterator[Frame]:
    """Frames from libmotioncapture (blocks in ``waitForNextFrame``)."""
    import motioncapture

    cfg: dict[str, str] = {"hostname": config.host}
    if config.system == "optitrack":
        # libmotioncapture takes a numeric address only (boost make_address).
        try:
            cfg["hostname"] = socket.gethostbyname(config.host)
        except OSError:
            raise ValueError(f"--host {config.host!r}: cannot resolve it") from None
        if config.port is not None:
            cfg["port_command"] = str(config.port)
        if config.interface is not None:
            cfg["interface_ip"] = config.interface
    elif config.system == "qualisys" and config.port is not None:
        cfg["port"] = str(config.port)
    if config.system == "mock":
        x, y, z = config.center
        cfg = {
            "rigid_bodies": ";".join(f"{n}({x},{y},{z},1,0,0,0)" for n in config.bodies),
            "frequency": str(round(config.rate_hz)),
        }
    try:
        mc = motioncapture.connect(config.system, cfg)
    except RuntimeError as exc:
        raise ValueError(f"--system {config.system}: {exc}") from None
    while True:
        mc.waitForNextFrame()
        arrival, wall = time.monotonic_ns(), time.time_ns()
        bodies: dict[str, Raw] = {}
        for name, rb in mc.rigidBodies.items():
            p, r = rb.position, rb.rotation
            bodies[name] = ((float(p[0]), float(p[1]), float(p[2])), (r.w, r.x, r.y, r.z))
        yield Frame(arrival, wall, bodies)


def sim_frames(config: BridgeConfig, *, stop: threading.Event | None = None) -> Iterator[Frame]:
    """Our ``sim-mock``: every body on the hover or circle path, at ``rate_hz`` (absolute
    deadlines, so the rate does not drift)."""
    period_ns = round(1e9 / config.rate_hz)
    start = time.monotonic_ns()
    n = 0
    while stop is None or not stop.is_set():
        n += 1
        deadline = start + n * period_ns
        delay = deadline - time.monotonic_ns()
        if delay > 0:
            time.sleep(delay / 1e9)
        arrival, wall = time.monotonic_ns(), time.time_ns()
        pos, quat = circle_pose(
            (arrival - start) / 1e9,
            center=config.center,
            radius=config.radius,
            period=config.period,
        )
        yield Frame(arrival, wall, dict.fromkeys(config.bodies, (pos, quat)))


class Bridge:
    """Turns frames into Poses on the bus and keeps the health figures.

    Args:
        config: The bridge's configuration.
        put: ``put(key, payload)``, e.g. a Zenoh session's ``put`` (or a publisher's).
    """

    def __init__(self, config: BridgeConfig, put: Callable[[str, bytes], Any]) -> None:
        self.config = config
        self.health = Health()
        self._put = put
        self._keys = {body: keys.mocap(vehicle) for body, vehicle in config.bodies.items()}

    def handle(self, frame: Frame) -> int:
        """Publishes every configured body in ``frame``; returns how many were put (a lost
        body is put too, as an invalid pose)."""
        self.health.frame(frame.arrival_ns / 1e9)
        put = 0
        for body, key in self._keys.items():
            raw = frame.bodies.get(body)
            try:
                if raw is None:
                    raise ValueError(body)
                pos, quat = to_project(
                    raw[0], raw[1], self.config.convention, self.config.offsets.get(body)
                )
            except ValueError:  # lost; libmotioncapture gives NaN for an occluded Vicon body
                self.health.lost(body)
                lost = Pose(
                    stamp_ns=frame.wall_ns, pos=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0),
                    source=self.config.bridge_id, valid=False,
                )  # fmt: skip
                self._put(key, encode(lost))
                put += 1
                continue
            self.health.seen(body, pos)
            msg = Pose(stamp_ns=frame.wall_ns, pos=pos, quat=quat, source=self.config.bridge_id)
            self._put(key, encode(msg))
            put += 1
        done = time.monotonic_ns()
        self.health.latency(frame.arrival_ns / 1e9, (done - frame.arrival_ns) / 1e9)
        return put

    def status(self) -> bytes:
        """The status payload (docs/protocol.md, "Mocap bridge status")."""
        body = {
            "schema": 1,
            "bridge": self.config.bridge_id,
            "system": self.config.system,
            "stamp_ns": time.time_ns(),
            "stamp_source": "arrival",
            "vehicles": dict(self.config.bodies),
            **self.health.summary(),
        }
        return json.dumps(body, allow_nan=False).encode()


def run(
    config: BridgeConfig,
    session: Any,
    *,
    frames: Iterator[Frame] | None = None,
    max_frames: int | None = None,
    status_period_s: float = 0.5,
) -> Bridge:
    """Runs the bridge on ``session`` until ``frames`` ends, ``max_frames``, or Ctrl-C."""
    pubs = {keys.mocap(v): session.declare_publisher(keys.mocap(v)) for v in config.bodies.values()}
    bridge = Bridge(config, lambda key, payload: pubs[key].put(payload))
    status_key = keys.mocap_status(config.bridge_id)
    source = frames
    if source is None:
        source = (
            sim_frames(config) if config.system == "sim-mock" else libmotioncapture_frames(config)
        )
    next_status = -math.inf
    for count, frame in enumerate(source, 1):
        bridge.handle(frame)
        now = time.monotonic()
        if now >= next_status:
            session.put(status_key, bridge.status())
            next_status = now + status_period_s
        if max_frames is not None and count >= max_frames:
            break
    session.put(status_key, bridge.status())
    return bridge
