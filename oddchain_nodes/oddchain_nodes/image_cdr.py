"""Fast CDR serialization of a mono8 ``sensor_msgs/Image`` (the camera's 2 MB frames).

rclpy's generic path converts a 2 Mpx ``uint8[]`` field element by element (measured: ~35 ms per
1920 x 1080 frame, which caps the camera below its 50 fps); this writes the same message as
``rclpy.serialization.serialize_message`` (tested: same length, same fields; alignment padding is
zero here, unspecified there) with one copy of the pixels, ready for
``publisher.publish(bytes)``; :func:`parse_mono8` reads such a message (ours or rclpy's) without
copying the pixels, for a ``raw=True`` subscription (rclpy's deserializer takes ~4 ms a frame,
a fifth of a core at 50 fps). Layout (XCDR1, little endian): encapsulation header, header.stamp
(int32 sec, uint32 nanosec), header.frame_id (string), height, width (uint32), encoding (string),
is_bigendian (uint8), step (uint32), data (uint32 length + bytes); each field aligned to its size
relative to the end of the encapsulation header.
"""
from __future__ import annotations

import struct

import numpy as np


def _string(buf: bytearray, text: str) -> None:
    _align(buf, 4)
    raw = text.encode() + b'\0'
    buf += struct.pack('<I', len(raw)) + raw


def _align(buf: bytearray, n: int) -> None:
    pad = (-(len(buf) - 4)) % n
    buf += b'\0' * pad


def serialize_mono8(sec: int, nanosec: int, frame_id: str, frame: np.ndarray) -> bytes:
    h, w = frame.shape
    buf = bytearray(b'\x00\x01\x00\x00')
    buf += struct.pack('<iI', sec, nanosec)
    _string(buf, frame_id)
    _align(buf, 4)
    buf += struct.pack('<II', h, w)
    _string(buf, 'mono8')
    buf += b'\x00'                                   # is_bigendian
    _align(buf, 4)
    buf += struct.pack('<II', w, h * w)              # step, data length
    return bytes(buf) + np.ascontiguousarray(frame, np.uint8).tobytes()


def _read_string(raw: memoryview, off: int) -> tuple[str, int]:
    off += (-(off - 4)) % 4
    (n,) = struct.unpack_from('<I', raw, off)
    return bytes(raw[off + 4:off + 4 + n - 1]).decode(), off + 4 + n


def parse_mono8(raw: bytes) -> tuple[int, int, str, np.ndarray]:
    """(stamp sec, stamp nanosec, encoding, pixels (height, width) view) of a serialized Image."""
    mv = memoryview(raw)
    sec, nanosec = struct.unpack_from('<iI', mv, 4)
    _frame_id, off = _read_string(mv, 12)
    off += (-(off - 4)) % 4
    h, w = struct.unpack_from('<II', mv, off)
    encoding, off = _read_string(mv, off + 8)
    off += 1                                          # is_bigendian
    off += (-(off - 4)) % 4
    step, n = struct.unpack_from('<II', mv, off)
    pixels = np.frombuffer(mv, np.uint8, count=n, offset=off + 8).reshape(h, step)[:, :w]
    return sec, nanosec, encoding, pixels
