"""A dependency-free TensorBoard scalar writer: TFRecord-framed `Event` protos
(`events.out.tfevents.*`) that TensorBoard reads like its own."""

from __future__ import annotations

import os
import pathlib
import socket
import struct
import time


def _crc32c_table() -> list[int]:
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
        table.append(c)
    return table


_TABLE = _crc32c_table()


def crc32c(data: bytes) -> int:
    """CRC-32C (Castagnoli), as TFRecord frames use."""
    c = 0xFFFFFFFF
    for b in data:
        c = _TABLE[(c ^ b) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


def _masked(data: bytes) -> int:
    c = crc32c(data)
    return (((c >> 15) | (c << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        out.append(b | (0x80 if n else 0))
        if not n:
            return bytes(out)


def _field(number: int, wire: int, payload: bytes) -> bytes:
    return _varint(number << 3 | wire) + payload


def _bytes_field(number: int, data: bytes) -> bytes:
    return _field(number, 2, _varint(len(data)) + data)


def scalar_event(tag: str, value: float, step: int, wall_time: float) -> bytes:
    """Event{wall_time=1: double, step=2: int64, summary=5: Summary{value=1: {tag=1,
    simple_value=2: float}}} serialised."""
    summary_value = _bytes_field(1, tag.encode()) + _field(2, 5, struct.pack("<f", value))
    summary = _bytes_field(1, summary_value)
    return (_field(1, 1, struct.pack("<d", wall_time)) + _field(2, 0, _varint(step))
            + _bytes_field(5, summary))


def record(data: bytes) -> bytes:
    """One TFRecord frame: length, its masked CRC, the data, its masked CRC."""
    header = struct.pack("<Q", len(data))
    return (header + struct.pack("<I", _masked(header)) + data
            + struct.pack("<I", _masked(data)))


class ScalarWriter:
    """Appends scalars to `<directory>/events.out.tfevents.<time>.<host>`."""

    def __init__(self, directory: str | os.PathLike):
        directory = pathlib.Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        now = time.time()
        self.path = directory / f"events.out.tfevents.{int(now)}.{socket.gethostname()}"
        version = _field(1, 1, struct.pack("<d", now)) + _bytes_field(3, b"brain.Event:2")
        with open(self.path, "ab") as f:
            f.write(record(version))

    def write(self, step: int, scalars: dict[str, float]) -> None:
        now = time.time()
        with open(self.path, "ab") as f:
            for tag, value in scalars.items():
                if value is not None:
                    f.write(record(scalar_event(tag, float(value), step, now)))
