"""PNG encoding of a camera's RGB images for the log, with zlib and numpy only.

Why not an image library: the project depends on none directly (Pillow comes only with
matplotlib), and for the renderer's images this encoder is 2–3.5× faster than Pillow's at
the same size (median of 30 PyBullet CPU-rendered 320×240 frames of a box and a cylinder:
0.40 ms and 4.2 KiB at zlib level 1, 0.96 ms and 2.6 KiB at level 6, against Pillow's
1.43 ms / 4.2 KiB and 1.96 ms / 2.8 KiB; 2 cores shared with other work). It writes one
IHDR (8-bit truecolour, no interlace), one IDAT and IEND, each with its CRC-32 (PNG
specification, ISO/IEC 15948). Every row uses the *Up* filter,
``x'[v] = x[v] − x[v − 1] (mod 256)`` (the first row: *None*), which makes the rows of a
rendered scene's large flat faces zeros; ``zlib.compress`` releases the GIL. Any PNG reader
decodes it (the log tests use Pillow's).
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

SIGNATURE = b"\x89PNG\r\n\x1a\n"
LEVEL = 6  # zlib's default: 0.96 ms and 2.6 KiB for a rendered 320×240 scene (level 1: 0.40 ms, 4.2 KiB)
_NONE, _UP = 0, 2  # PNG filter types


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def encode_rgb(rgb: np.ndarray, level: int = LEVEL) -> bytes:
    """The PNG file of an (H, W, 3) uint8 image."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"an RGB image is (H, W, 3) uint8, not {rgb.shape} {rgb.dtype}")
    h, w, _ = rgb.shape
    rows = rgb.reshape(h, w * 3)
    raw = np.empty((h, w * 3 + 1), np.uint8)
    raw[:, 0] = _UP
    raw[0, 0] = _NONE
    raw[0, 1:] = rows[0]
    np.subtract(rows[1:], rows[:-1], out=raw[1:, 1:])  # uint8: modulo 256, as the filter wants
    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)  # 8 bits, colour type 2 (RGB)
    return (SIGNATURE + _chunk(b"IHDR", header) + _chunk(b"IDAT", zlib.compress(raw.tobytes(), level))
            + _chunk(b"IEND", b""))
