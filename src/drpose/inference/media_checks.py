"""What an image file's bytes say before OpenCV decodes it: its format, its size in pixels, and whether its
data is complete.

OpenCV decodes a JPEG cut short, or a PNG whose compressed rows end early, into a picture whose missing part
is grey, and says nothing (libjpeg's "Premature end of JPEG file" is a warning on stderr). So the media
reader (:mod:`drpose.inference.media_reader`) checks the file's structure itself: a PNG's chunks (IHDR
first, at least one IDAT) must each fit in the file and match their CRC-32 up to ``IEND``; a JPEG's segments must each fit, and its last scan
must be followed by the ``EOI`` marker. Other formats (BMP, TIFF, WebP) are not checked (``format`` "other").

Standard library only: it runs in drpose's environment and, loaded by path, in the detector environment
(:mod:`drpose.inference.detector_worker`), where drpose is not installed.
"""

from __future__ import annotations

import mmap
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

# A photo above this is refused before decoding (3 bytes per pixel: 750 MB); the detector's OpenCV is given
# the same limit (OPENCV_IO_MAX_IMAGE_PIXELS) for the formats whose size is not read here.
MAX_IMAGE_PIXELS = 250_000_000
# Frames above this (2048 x 2048) are reduced to it before detection: BlazePose itself sees 256 x 256 crops.
DETECT_MAX_PIXELS = 2048 * 2048
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
JPEG_SOI = b"\xff\xd8"
# The first bytes of the other image formats OpenCV reads (BMP, TIFF little/big endian, WebP's RIFF).
OTHER_SIGNATURES = {b"BM": "bmp", b"II*\x00": "tiff", b"MM\x00*": "tiff", b"RIFF": "webp"}
# JPEG start-of-frame markers (they carry the size): C0-CF except DHT (C4), JPG (C8) and DAC (CC).
_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
# Markers without a length field: TEM, RST0-7 (SOI and EOI are handled apart).
_STANDALONE = frozenset([0x01, *range(0xD0, 0xD8)])


@dataclass(frozen=True)
class ImageCheck:
    """An image file's format (png | jpeg | bmp | tiff | webp | unknown), size from its header (None when
    unknown), and ``damage``: why its data is incomplete or corrupt, None when complete or not checked."""

    format: str
    width: int | None = None
    height: int | None = None
    damage: str | None = None

    @property
    def pixels(self) -> int | None:
        return self.width * self.height if self.width is not None and self.height is not None else None


def check_png(data: bytes | mmap.mmap) -> ImageCheck:
    """Walk a PNG's chunks (length, type, data, CRC-32 of type and data) from the signature to ``IEND``."""
    width = height = None
    pos = len(PNG_SIGNATURE)
    seen_idat = False
    while True:
        if pos + 12 > len(data):
            return ImageCheck("png", width, height, f"truncated: the file ends at byte {len(data)} before the "
                                                    f"IEND chunk that closes a PNG")
        length, kind = struct.unpack_from(">I4s", data, pos)
        name = kind.decode("latin-1")
        end = pos + 12 + length
        if end > len(data):
            return ImageCheck("png", width, height, f"truncated: its {name!r} chunk at byte {pos} needs {length} "
                                                    f"bytes, the file ends {end - len(data)} bytes short")
        (crc,) = struct.unpack_from(">I", data, end - 4)
        if zlib.crc32(data[pos + 4:end - 4]) != crc:
            return ImageCheck("png", width, height, f"corrupt: the CRC-32 of its {name!r} chunk at byte {pos} "
                                                    f"does not match its data")
        if (pos == len(PNG_SIGNATURE)) != (kind == b"IHDR") or (kind == b"IHDR" and length != 13):
            return ImageCheck("png", width, height, f"corrupt: a PNG starts with one 13-byte IHDR chunk, found "
                                                    f"{name!r} of {length} bytes at byte {pos}")
        if kind == b"IHDR":
            width, height = struct.unpack_from(">II", data, pos + 8)
        seen_idat |= kind == b"IDAT"
        if kind == b"IEND":
            damage = None if seen_idat else "corrupt: the PNG has no IDAT chunk (no picture data)"
            return ImageCheck("png", width, height, damage)
        pos = end


def _next_marker(data: bytes | mmap.mmap, pos: int) -> int:
    """The offset of the first marker (0xFF then neither 0x00, 0xFF nor RST0-7) at or after ``pos`` in
    entropy-coded data, or -1 when the data ends first."""
    while True:
        pos = data.find(b"\xff", pos)
        if pos < 0 or pos + 1 >= len(data):
            return -1
        following = data[pos + 1]
        if following == 0x00 or following == 0xFF or 0xD0 <= following <= 0xD7:
            pos += 1
            continue
        return pos


def check_jpeg(data: bytes | mmap.mmap) -> ImageCheck:
    """Walk a JPEG's segments from ``SOI``: each must fit in the file, and after the scans comes ``EOI``."""
    width = height = None
    pos = len(JPEG_SOI)
    while True:
        if pos + 2 > len(data):
            return ImageCheck("jpeg", width, height, f"truncated: the file ends at byte {len(data)} without the "
                                                     f"EOI marker that closes a JPEG")
        if data[pos] != 0xFF:
            return ImageCheck("jpeg", width, height, f"corrupt: byte {pos} should start a JPEG marker (0xFF), "
                                                     f"it is 0x{data[pos]:02X}")
        marker = data[pos + 1]
        if marker == 0xFF:  # fill byte before a marker
            pos += 1
            continue
        if marker == 0xD9:
            return ImageCheck("jpeg", width, height)
        if marker in _STANDALONE:
            pos += 2
            continue
        if pos + 4 > len(data):
            return ImageCheck("jpeg", width, height, f"truncated: the file ends inside the marker at byte {pos}")
        (length,) = struct.unpack_from(">H", data, pos + 2)
        end = pos + 2 + length
        if length < 2 or end > len(data):
            return ImageCheck("jpeg", width, height, f"truncated: its segment 0xFF{marker:02X} at byte {pos} "
                                                     f"needs {length} bytes, the file ends at byte {len(data)}")
        if marker in _SOF and length >= 7:
            height, width = struct.unpack_from(">HH", data, pos + 5)
        if marker != 0xDA:
            pos = end
            continue
        pos = _next_marker(data, end)  # a scan: entropy-coded data up to the next marker
        if pos < 0:
            return ImageCheck("jpeg", width, height, f"truncated: the file ends at byte {len(data)} inside the "
                                                     f"compressed picture data, without the EOI marker")


def check_image_bytes(data: bytes | mmap.mmap) -> ImageCheck:
    """The format by the first bytes; PNG and JPEG structure checked (module docstring)."""
    head = bytes(data[:12])
    if head.startswith(PNG_SIGNATURE):
        return check_png(data)
    if head.startswith(JPEG_SOI):
        return check_jpeg(data)
    for signature, name in OTHER_SIGNATURES.items():
        if head.startswith(signature) and (name != "webp" or head[8:12] == b"WEBP"):
            return ImageCheck(name)
    return ImageCheck("unknown")


def check_image_file(path: str | Path) -> ImageCheck:
    """:func:`check_image_bytes` of a file, mapped into memory rather than read (a large JPEG stays on disk)."""
    with open(path, "rb") as f:
        if f.seek(0, 2) == 0:
            return ImageCheck("unknown", damage="empty: the file has no bytes")
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as data:
            return check_image_bytes(data)
