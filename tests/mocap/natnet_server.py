"""A small OptiTrack NatNet server for tests, written from NatNet's public packet format.

It plays what Motive's streaming engine sends, on loopback only, so that libmotioncapture's
own NatNet parser (PyPI ``motioncapture``, type ``optitrack``) reads a real protocol:

- On the **command port** (UDP, Motive's default 1510; here any free port): a client sends
  ``NAT_CONNECT`` (0); the server answers ``NAT_SERVERINFO`` (1): application name
  (256 bytes), application version (4 bytes), NatNet version (4 bytes), then the
  connection info: high-resolution clock frequency (uint64, ticks/s), data port (uint16),
  multicast flag (uint8), multicast group (4 bytes). A ``NAT_REQUEST_MODELDEF`` (4) gets
  ``NAT_MODELDEF`` (5): the data descriptions (marker sets and rigid bodies with their
  names and streaming ids). Any other request gets ``NAT_UNRECOGNIZED_REQUEST`` (100).
- On the **data port**: ``NAT_FRAMEOFDATA`` (7) at the frame rate, to every client that
  connected (unicast, to the client's address at the data port), or to a multicast group.
  Each frame: frame number, marker sets, legacy unlabeled markers, rigid bodies (id,
  position in m, quaternion x, y, z, w, mean marker error, params: bit 0 "tracking valid"),
  skeletons, assets (4.1+), labeled markers, force plates, devices, timecode, timestamp (s,
  double), the three high-resolution stamps (3.0+: mid-exposure, camera data received,
  transmit, in clock ticks), the precision timestamp (4.1+), frame params, and the end tag.
  From NatNet 4.1 every list's count is followed by its size in bytes, and every data
  description by its size.

Every packet starts with a little-endian uint16 message id and a uint16 payload size. All
numbers are little endian. Loops are bounded: the server stops after ``max_seconds``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import select
import socket
import struct
import threading
import time
from collections.abc import Iterator, Sequence

__all__ = ["NAT_CONNECT", "NAT_MODELDEF", "NAT_REQUEST_MODELDEF", "NatNetServer", "free_udp_port"]

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST = 2
NAT_RESPONSE = 3
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_FRAMEOFDATA = 7
NAT_UNRECOGNIZED_REQUEST = 100

_CLOCK_HZ = 10_000_000  # Motive's high-resolution clock on Windows (QueryPerformanceCounter)
_DESC_MARKERSET = 0
_DESC_RIGIDBODY = 1

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
    return port


def _cstr(text: str) -> bytes:
    return text.encode() + b"\0"


def _packet(message: int, payload: bytes) -> bytes:
    if len(payload) > 0xFFFF:
        raise ValueError("NatNet packet payload over 65535 bytes")
    return struct.pack("<HH", message, len(payload)) + payload


@dataclasses.dataclass
class _Body:
    id: int
    name: str
    pos: Vec3 = (0.0, 0.0, 0.0)
    quat: Quat = (1.0, 0.0, 0.0, 0.0)  # w, x, y, z
    tracked: bool = True
    markers: tuple[Vec3, ...] = ((0.05, 0.0, 0.0), (-0.05, 0.0, 0.0), (0.0, 0.0, 0.06))


class NatNetServer:
    """Motive's NatNet streaming, for one test.

    Args:
        bodies: The rigid bodies' names (streaming ids 1, 2, … in this order).
        version: The NatNet version served (major, minor, build, revision), e.g. (4, 1, 0, 0)
            for Motive 3.1, (3, 1, 0, 0) for Motive 2.1.
        rate_hz: Frame rate, Hz.
        multicast: A multicast group to stream to (then ``IsMulticast`` is set), or None for
            unicast to each connected client.
        max_seconds: The server stops by itself after this long, s.
    """

    def __init__(
        self,
        bodies: Sequence[str],
        *,
        version: tuple[int, int, int, int] = (4, 1, 0, 0),
        rate_hz: float = 120.0,
        multicast: str | None = None,
        max_seconds: float = 60.0,
    ) -> None:
        if version[:2] < (3, 0):
            raise ValueError("NatNet 3.0 or later (Motive 2.0+) only")
        self.version = version
        self.rate_hz = rate_hz
        self.multicast = multicast
        self.max_seconds = max_seconds
        self._bodies = [_Body(i + 1, name) for i, name in enumerate(bodies)]
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._cmd = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._cmd.bind(("127.0.0.1", 0))
        self.command_port: int = self._cmd.getsockname()[1]
        self.data_port = free_udp_port()
        self._data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._data.bind(("127.0.0.1", 0))
        if multicast is not None:
            self._data.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
            self._data.setsockopt(
                socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1")
            )
        self._clients: list[str] = []
        self.requests: list[int] = []
        """Message ids of the requests received, in order."""
        self.frames_sent = 0
        self._thread = threading.Thread(target=self._serve, name="natnet-server", daemon=True)
        self._t0 = time.monotonic()

    # ------------------------------------------------------------------ control

    def set(self, name: str, pos: Vec3, quat: Quat, *, tracked: bool = True) -> None:
        """The pose streamed from now on for body ``name``.

        Args:
            name: A rigid body's name.
            pos: Position in Motive's frame, m.
            quat: Attitude w, x, y, z (sent in NatNet's x, y, z, w order).
            tracked: The "tracking valid" flag; a body that is not tracked still goes out,
                with whatever pose is given, as Motive sends it.
        """
        with self._lock:
            body = next(b for b in self._bodies if b.name == name)
            body.pos, body.quat, body.tracked = pos, quat, tracked

    def start(self) -> NatNetServer:
        """Starts serving on a thread; returns self."""
        self._t0 = time.monotonic()
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stops the thread and closes the sockets."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5.0)
        self._cmd.close()
        self._data.close()

    def __enter__(self) -> NatNetServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ packets

    def _at_least(self, major: int, minor: int) -> bool:
        return (self.version[0], self.version[1]) >= (major, minor)

    def server_info(self) -> bytes:
        """The ``NAT_SERVERINFO`` packet."""
        group = socket.inet_aton(self.multicast) if self.multicast else b"\0\0\0\0"
        payload = (
            b"Motive".ljust(256, b"\0")
            + bytes((3, 1, 0, 0))  # the application's version
            + bytes(self.version)
            + struct.pack("<QH?", _CLOCK_HZ, self.data_port, self.multicast is not None)
            + group
        )
        return _packet(NAT_SERVERINFO, payload)

    def _description(self, kind: int, data: bytes) -> bytes:
        size = struct.pack("<i", len(data)) if self._at_least(4, 1) else b""
        return struct.pack("<i", kind) + size + data

    def model_def(self) -> bytes:
        """The ``NAT_MODELDEF`` packet: a marker set and a rigid body per body."""
        datasets: list[bytes] = []
        with self._lock:
            bodies = [dataclasses.replace(b) for b in self._bodies]
        for b in bodies:
            names = b"".join(_cstr(f"Marker{j + 1}") for j in range(len(b.markers)))
            datasets.append(
                self._description(
                    _DESC_MARKERSET, _cstr(b.name) + struct.pack("<i", len(b.markers)) + names
                )
            )
        for b in bodies:
            n = len(b.markers)
            # Name, id, parent (none), offset from the parent (m), the markers (3.0+).
            data = _cstr(b.name) + struct.pack("<ii3fi", b.id, -1, 0.0, 0.0, 0.0, n)
            data += b"".join(struct.pack("<3f", *m) for m in b.markers)
            data += struct.pack(f"<{n}i", *([0] * n))  # active labels: passive markers
            if self._at_least(4, 0):
                data += b"".join(_cstr(f"Marker{j + 1}") for j in range(n))
            datasets.append(self._description(_DESC_RIGIDBODY, data))
        return _packet(NAT_MODELDEF, struct.pack("<i", len(datasets)) + b"".join(datasets))

    def _list(self, items: Sequence[bytes]) -> bytes:
        """A count, its byte size from NatNet 4.1, and the items."""
        body = b"".join(items)
        size = struct.pack("<i", len(body)) if self._at_least(4, 1) else b""
        return struct.pack("<i", len(items)) + size + body

    def frame(self, number: int) -> bytes:
        """One ``NAT_FRAMEOFDATA`` packet with every body's current pose."""
        with self._lock:
            bodies = [dataclasses.replace(b) for b in self._bodies]
        now = time.monotonic() - self._t0
        marker_sets = []
        rigid_bodies = []
        labeled = []
        for b in bodies:
            w, x, y, z = b.quat
            world = [
                (b.pos[0] + m[0], b.pos[1] + m[1], b.pos[2] + m[2]) if b.tracked else m
                for m in b.markers
            ]
            marker_sets.append(
                _cstr(b.name)
                + struct.pack("<i", len(world))
                + b"".join(struct.pack("<3f", *m) for m in world)
            )
            error = 0.0002 if b.tracked else 0.0  # mean marker error, m
            params = 0x01 if b.tracked else 0x00  # bit 0: tracking valid
            rigid_bodies.append(struct.pack("<i3f4ffh", b.id, *b.pos, x, y, z, w, error, params))
            for j, m in enumerate(world):
                # Legacy label: the asset id in the high word, the member in the low word.
                # Size 14 mm; params: model solved, or occluded; residual 0.3 mm.
                flags = 0x04 if b.tracked else 0x01
                labeled.append(
                    struct.pack("<i3ffhf", (b.id << 16) | (j + 1), *m, 0.014, flags, 3e-4)
                )
        out = struct.pack("<i", number)
        out += self._list(marker_sets)
        out += self._list([])  # legacy "other" markers
        out += self._list(rigid_bodies)
        out += self._list([])  # skeletons
        if self._at_least(4, 1):
            out += self._list([])  # assets
        out += self._list(labeled)
        out += self._list([])  # force plates
        out += self._list([])  # devices
        out += struct.pack("<II", 0, 0)  # timecode, subframe
        out += struct.pack("<d", now)  # s
        ticks = round(now * _CLOCK_HZ)
        # Mid-exposure, camera data received (4 ms on), transmitted (1 ms on), in ticks.
        out += struct.pack("<QQQ", ticks, ticks + _CLOCK_HZ // 250, ticks + _CLOCK_HZ // 200)
        if self._at_least(4, 1):
            wall = time.time()
            out += struct.pack("<II", int(wall), int((wall % 1.0) * 2**32))
        out += struct.pack("<h", 0)  # frame params: not recording, models unchanged
        out += struct.pack("<i", 0)  # end of data
        return _packet(NAT_FRAMEOFDATA, out)

    # ------------------------------------------------------------------ serving

    def _answer(self, packet: bytes, sender: tuple[str, int]) -> None:
        if len(packet) < 4:
            return
        message, _size = struct.unpack_from("<HH", packet)
        self.requests.append(message)
        if message == NAT_CONNECT:
            reply = self.server_info()
            with self._lock:
                if sender[0] not in self._clients:
                    self._clients.append(sender[0])
        elif message == NAT_REQUEST_MODELDEF:
            reply = self.model_def()
        else:
            reply = _packet(NAT_UNRECOGNIZED_REQUEST, b"")
        self._cmd.sendto(reply, sender)

    def _targets(self) -> Iterator[tuple[str, int]]:
        if self.multicast is not None:
            yield (self.multicast, self.data_port)
            return
        with self._lock:
            clients = list(self._clients)
        for host in clients:
            yield (host, self.data_port)

    def _serve(self) -> None:
        period = 1.0 / self.rate_hz
        end = self._t0 + self.max_seconds
        next_frame = time.monotonic()
        number = 0
        while not self._stop.is_set() and time.monotonic() < end:
            timeout = max(0.0, next_frame - time.monotonic())
            ready, _, _ = select.select([self._cmd], [], [], timeout)
            if ready:
                with contextlib.suppress(OSError):
                    packet, sender = self._cmd.recvfrom(65535)
                    self._answer(packet, sender)
                continue
            next_frame += period
            if next_frame < time.monotonic() - 10 * period:
                next_frame = time.monotonic()  # a stall (loaded machine): no burst after it
            number += 1
            data = self.frame(number)
            for target in self._targets():
                # Until the client has bound the data port, frames to it are refused.
                with contextlib.suppress(OSError):
                    self._data.sendto(data, target)
                    self.frames_sent += 1
