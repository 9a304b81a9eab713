"""MoCap input: a documented UDP frame, a CSV replay source, and the interface for others.

UDP frame (little-endian): header ``<4sBHd`` = magic ``b"TBMC"``, version 1, marker count, timestamp
(s), then per marker ``<Ifff`` = marker id, x, y, z (m, world frame, z up). One frame per packet.
A NatNet, VRPN or ROS bridge implements :class:`MocapSource` (``latest``) and nothing else.
"""

from __future__ import annotations

import csv
import socket
import struct
import time
from pathlib import Path

import numpy as np

MAGIC = b"TBMC"
VERSION = 1
HEADER = struct.Struct("<4sBHd")
MARKER = struct.Struct("<Ifff")

Frame = tuple[float, dict[int, np.ndarray]]  # (timestamp s, marker id -> xyz m)


def pack_frame(timestamp: float, markers: dict[int, np.ndarray]) -> bytes:
    """One UDP packet for a frame."""
    body = b"".join(MARKER.pack(int(k), *map(float, v)) for k, v in sorted(markers.items()))
    return HEADER.pack(MAGIC, VERSION, len(markers), float(timestamp)) + body


def unpack_frame(packet: bytes) -> Frame | None:
    """The frame in a packet, or None for a packet that is not one."""
    if len(packet) < HEADER.size:
        return None
    magic, version, count, stamp = HEADER.unpack_from(packet)
    if magic != MAGIC or version != VERSION or len(packet) != HEADER.size + count * MARKER.size:
        return None
    markers = {}
    for k in range(count):
        mid, x, y, z = MARKER.unpack_from(packet, HEADER.size + k * MARKER.size)
        markers[mid] = np.array([x, y, z])
    return stamp, markers


class MocapSource:
    """Where end-cap markers come from. ``received`` is the local monotonic time of the newest frame."""

    received: float | None = None

    def latest(self) -> Frame | None:
        """The newest frame received so far (None before the first)."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the source."""


class UdpMocap(MocapSource):
    """Frames from UDP packets; reading drains the socket and keeps the newest frame."""

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self._frame: Frame | None = None

    def latest(self) -> Frame | None:
        while True:
            try:
                packet = self.sock.recv(65536)
            except BlockingIOError:
                return self._frame
            frame = unpack_frame(packet)
            if frame is not None and (self._frame is None or frame[0] >= self._frame[0]):
                self._frame, self.received = frame, time.monotonic()

    def close(self) -> None:
        self.sock.close()


class CsvMocap(MocapSource):
    """Replay of a recording with columns ``t, marker, x, y, z``; ``latest`` follows a clock."""

    def __init__(self, path: Path) -> None:
        rows: dict[float, dict[int, np.ndarray]] = {}
        with Path(path).open(newline="") as fh:
            for row in csv.DictReader(fh):
                rows.setdefault(float(row["t"]), {})[int(row["marker"])] = np.array(
                    [float(row["x"]), float(row["y"]), float(row["z"])]
                )
        self.frames = sorted(rows.items())
        self.t0: float | None = None

    def latest(self, now: float | None = None) -> Frame | None:
        now = time.monotonic() if now is None else now
        if self.t0 is None:
            self.t0 = now
        elapsed = now - self.t0
        best = None
        for stamp, markers in self.frames:
            if stamp - self.frames[0][0] > elapsed:
                break
            best = (stamp, markers)
        self.received = now if best is not None else None
        return best


def send_frame(sock: socket.socket, address: tuple[str, int], timestamp: float, markers: dict[int, np.ndarray]) -> None:
    """Send one frame (the twin streams with this)."""
    sock.sendto(pack_frame(timestamp, markers), address)
