"""Image headers read before decoding (issue 20, items 10 and 18): the declared size of every
accepted format, the pixel limit, PNGs cut short and float TIFFs, without the libraries' lines."""

from __future__ import annotations

import struct
import zlib

import cv2
import numpy as np
import pytest

from synthloc import fileio
from synthloc.image_header import DEFAULT_MAX_PIXELS, MAX_PIXELS_ENV, max_pixels, read_header

IMAGE = (np.arange(30 * 40 * 3) % 251).astype(np.uint8).reshape(30, 40, 3)


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def bomb_png(width: int = 30000, height: int = 30000) -> bytes:
    """A small PNG that declares ``width`` x ``height`` RGB pixels (its data: a few zero rows)."""
    data = zlib.compress((b"\0" * (1 + 3 * width)) * 4, 9)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + _chunk(b"IDAT", data) + _chunk(b"IEND", b""))


@pytest.mark.parametrize("ext, params", [(".png", []), (".jpg", []), (".bmp", []), (".tif", []), (".webp", []),
                                         (".webp", [cv2.IMWRITE_WEBP_QUALITY, 101])])
def test_the_header_gives_the_declared_size(ext, params):
    ok, data = cv2.imencode(ext, IMAGE, params)
    header = read_header(data.tobytes())
    assert (header.width, header.height) == (40, 30) and not header.truncated and header.wide_samples is None
    assert read_header(b"not an image") is None and read_header(data.tobytes()[:6]) is None


def test_an_image_above_the_pixel_limit_is_refused_before_decoding(tmp_path, monkeypatch):
    path = tmp_path / "bomb.png"
    path.write_bytes(bomb_png())
    assert path.stat().st_size < 200_000
    with pytest.raises(ValueError, match=r"bomb.png declares 30000x30000 pixels \(900 million\), more than the "
                                         rf"limit of 200 million: .*{MAX_PIXELS_ENV}"):
        fileio.read_image(path)
    cv2.imwrite(str(tmp_path / "small.png"), IMAGE)
    monkeypatch.setenv(MAX_PIXELS_ENV, "1000")
    assert max_pixels() == 1000
    with pytest.raises(ValueError, match="declares 40x30 pixels"):
        fileio.read_image(tmp_path / "small.png")
    monkeypatch.setenv(MAX_PIXELS_ENV, "lots")
    with pytest.raises(ValueError, match=f"{MAX_PIXELS_ENV}='lots': expected a positive number of pixels"):
        fileio.read_image(tmp_path / "small.png")
    monkeypatch.delenv(MAX_PIXELS_ENV)
    assert max_pixels() == DEFAULT_MAX_PIXELS
    assert fileio.read_image(tmp_path / "small.png").shape == (30, 40, 3)


def test_a_cut_png_and_a_float_tiff_say_why_without_the_libraries_lines(tmp_path, capfd):
    ok, data = cv2.imencode(".png", IMAGE)
    (tmp_path / "cut.png").write_bytes(data.tobytes()[: data.size // 2])
    cv2.imwrite(str(tmp_path / "float.tif"), np.random.default_rng(0).random((30, 40)).astype(np.float32))
    ok, data = cv2.imencode(".jpg", IMAGE)
    (tmp_path / "cut.jpg").write_bytes(data.tobytes()[: data.size // 2])
    capfd.readouterr()
    with pytest.raises(ValueError, match=r"cut.png cannot be decoded: it is truncated \(its PNG data ends after "
                                         r"\d+ bytes, before the IEND chunk\)"):
        fileio.read_image(tmp_path / "cut.png")
    with pytest.raises(ValueError, match="float.tif cannot be decoded: it is a TIFF of 32-bit floating-point "
                                         "samples: expected 8- or 16-bit integer samples"):
        fileio.read_image(tmp_path / "float.tif", cv2.IMREAD_GRAYSCALE)
    with pytest.raises(ValueError, match="cut.jpg cannot be decoded: it is truncated"):
        fileio.read_image(tmp_path / "cut.jpg")
    assert capfd.readouterr().err == ""  # no libpng / libtiff / OpenCV line
    assert fileio.read_image(tmp_path / "float.tif", cv2.IMREAD_UNCHANGED).dtype == np.float32  # depth maps
