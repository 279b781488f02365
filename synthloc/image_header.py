"""What an image file's header says, read before anything is decoded (``fileio.read_image``).

OpenCV has no header-only API: ``cv2.imdecode`` allocates the whole declared image (a 109 KB
PNG may declare 30000x30000 pixels, 2.7 GB decoded) and reports a damaged file by returning None
after libpng or libtiff printed a line of their own. This module reads the few header bytes of the
formats the project accepts (PNG IHDR, JPEG SOF, BMP, TIFF IFD0, WebP VP8/VP8L/VP8X) to give the
declared size, so that ``read_image`` can refuse an image above ``max_pixels()`` before decoding
it, and names the defects OpenCV would only fail on: a PNG cut short (its chunks end before IEND)
and TIFF samples OpenCV reads only with ``IMREAD_UNCHANGED``/``IMREAD_ANYDEPTH`` (32/64-bit or
floating-point). A file this module does not recognise gets no header (None): OpenCV decides.

The pixel limit is ``DEFAULT_MAX_PIXELS`` (200 million: a 200 MP phone photo, 0.6 GB decoded as
8-bit BGR), or the environment variable ``SYNTHLOC_MAX_IMAGE_PIXELS``.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass

import cv2

MAX_PIXELS_ENV = "SYNTHLOC_MAX_IMAGE_PIXELS"
DEFAULT_MAX_PIXELS = 200_000_000
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# JPEG start-of-frame markers: C0-CF without DHT (C4), JPG (C8) and DAC (CC).
_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


@dataclass(frozen=True)
class ImageHeader:
    """An image file's format and declared size; ``truncated``: its data ends too early (PNG);
    ``wide_samples``: TIFF samples of more than 16 bits or floating point."""

    format: str
    width: int
    height: int
    truncated: bool = False
    wide_samples: str | None = None

    @property
    def pixels(self) -> int:
        return self.width * self.height


def max_pixels() -> int:
    """The most pixels ``read_image`` decodes: ``SYNTHLOC_MAX_IMAGE_PIXELS``, else the default.

    Raises:
        ValueError: the variable is not a positive integer.
    """
    text = os.environ.get(MAX_PIXELS_ENV)
    if text is None:
        return DEFAULT_MAX_PIXELS
    try:
        value = int(text.replace("_", ""))
    except ValueError:
        value = 0
    if value <= 0:
        raise ValueError(f"{MAX_PIXELS_ENV}={text!r}: expected a positive number of pixels, e.g. "
                         f"{DEFAULT_MAX_PIXELS}")
    return value


def check_header(path: str | os.PathLike, header: ImageHeader, flags: int) -> None:
    """Refuse what the header already tells, before decoding with ``cv2.imdecode(data, flags)``.

    Raises:
        ValueError: more pixels than ``max_pixels()``, a PNG cut short, or TIFF samples of more
            than 16 bits or floating point where ``flags`` do not keep the depth.
    """
    limit = max_pixels()
    if header.pixels > limit:
        raise ValueError(f"image {path} declares {header.width}x{header.height} pixels ({header.pixels / 1e6:.0f} "
                         f"million), more than the limit of {limit / 1e6:g} million: expected a smaller image (the "
                         f"limit is the environment variable {MAX_PIXELS_ENV})")
    if header.truncated:
        raise ValueError(f"image {path} cannot be decoded: it is truncated (its PNG data ends after "
                         f"{os.path.getsize(path)} bytes, before the IEND chunk): expected a whole PNG file")
    if header.wide_samples and not flags & cv2.IMREAD_ANYDEPTH:
        raise ValueError(f"image {path} cannot be decoded: it is a TIFF of {header.wide_samples} samples: expected "
                         "8- or 16-bit integer samples (PNG, JPEG, BMP, TIFF or WebP)")


def read_header(data: bytes) -> ImageHeader | None:
    """The header of an encoded image (the whole file's bytes), or None: not a PNG, JPEG, BMP,
    TIFF or WebP this module can read (OpenCV may still decode it)."""
    try:
        if data.startswith(_PNG_SIGNATURE):
            return _png(data)
        if data.startswith(b"\xff\xd8"):
            return _jpeg(data)
        if data.startswith(b"BM"):
            return _bmp(data)
        if data[:4] in (b"II*\x00", b"MM\x00*"):
            return _tiff(data)
        if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
            return _webp(data)
    except (struct.error, IndexError):
        return None  # a header cut short: OpenCV will fail on it and say so
    return None


def _png(data: bytes) -> ImageHeader | None:
    if data[12:16] != b"IHDR":
        return None
    width, height = struct.unpack(">II", data[16:24])
    pos, truncated = 8, True
    while pos + 8 <= len(data):  # walk the chunks: length, type, data, CRC
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        pos += 12 + length
        if kind == b"IEND":
            truncated = pos > len(data)
            break
    return ImageHeader("PNG", width, height, truncated=truncated)


def _jpeg(data: bytes) -> ImageHeader | None:
    pos = 2
    while pos + 4 <= len(data):
        if data[pos] != 0xFF:
            return None
        marker = data[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        if marker in (0x01, *range(0xD0, 0xD8)):  # markers without a length
            pos += 2
            continue
        (length,) = struct.unpack(">H", data[pos + 2:pos + 4])
        if marker in _SOF:
            height, width = struct.unpack(">HH", data[pos + 5:pos + 9])
            return ImageHeader("JPEG", width, height)
        if marker == 0xDA:  # start of scan before any frame header
            return None
        pos += 2 + length
    return None


def _bmp(data: bytes) -> ImageHeader | None:
    (size,) = struct.unpack("<I", data[14:18])
    if size == 12:  # OS/2 BITMAPCOREHEADER
        width, height = struct.unpack("<HH", data[18:22])
    else:
        width, height = struct.unpack("<ii", data[18:26])
    return ImageHeader("BMP", abs(width), abs(height))


def _tiff(data: bytes) -> ImageHeader | None:
    order = "<" if data[:2] == b"II" else ">"
    (offset,) = struct.unpack(order + "I", data[4:8])
    (count,) = struct.unpack(order + "H", data[offset:offset + 2])
    tags: dict[int, int] = {}
    for k in range(count):
        entry = data[offset + 2 + 12 * k:offset + 14 + 12 * k]
        tag, kind, n = struct.unpack(order + "HHI", entry[:8])
        if kind not in (3, 4):  # SHORT, LONG
            continue
        size = 2 if kind == 3 else 4
        # The first value: in the entry when the values fit in 4 bytes, else at the offset it holds.
        (at,) = struct.unpack(order + "I", entry[8:12])
        where = entry[8:8 + size] if n * size <= 4 else data[at:at + size]
        (tags[tag],) = struct.unpack(order + ("H" if kind == 3 else "I"), where)
    if 256 not in tags or 257 not in tags:
        return None
    bits, sample_format = tags.get(258, 1), tags.get(339, 1)
    wide = None
    if sample_format == 3:
        wide = f"{bits}-bit floating-point"
    elif bits > 16:
        wide = f"{bits}-bit integer"
    return ImageHeader("TIFF", tags[256], tags[257], wide_samples=wide)


def _webp(data: bytes) -> ImageHeader | None:
    kind = data[12:16]
    if kind == b"VP8X":
        width = 1 + int.from_bytes(data[24:27], "little")
        height = 1 + int.from_bytes(data[27:30], "little")
    elif kind == b"VP8L":
        (bits,) = struct.unpack("<I", data[21:25])
        width, height = 1 + (bits & 0x3FFF), 1 + ((bits >> 14) & 0x3FFF)
    elif kind == b"VP8 ":
        width, height = (v & 0x3FFF for v in struct.unpack("<HH", data[26:30]))
    else:
        return None
    return ImageHeader("WebP", width, height)
