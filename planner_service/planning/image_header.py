"""What a map image's header says (its size and pixel format), read without decoding the pixels.

A map image may come from anyone (an upload), and a 30-byte file can claim 100000 x 100000
pixels: the size is checked against the limits from the header first. The formats are the ones
map_server maps come in: binary and ASCII PNM (PBM, PGM, PPM) and PNG.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from planner_service.protocol.errors import invalid_map

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class ImageHeader:
    format: str  # "pnm" or "png"
    width: int
    height: int
    missing_bytes: int = 0  # a binary PNM's pixel bytes that the file lacks (0: complete, or unknown)

    def check_complete(self, where: str) -> None:
        """OpenCV pads a truncated binary PNM with zeros (obstacles): refuse it instead."""
        if self.missing_bytes:
            raise invalid_map(f"{where}: the image is truncated ({self.missing_bytes} pixel bytes missing)")


def read_image_header(data: bytes, where: str) -> ImageHeader:
    if data[:8] == PNG_SIGNATURE:
        return _png_header(data, where)
    if data[:1] == b"P" and data[1:2] in (b"1", b"2", b"3", b"4", b"5", b"6"):
        return _pnm_header(data, where)
    raise invalid_map(f"{where}: the image is neither PGM/PPM nor PNG (the formats map images come in)")


def _png_header(data: bytes, where: str) -> ImageHeader:
    # The first chunk is IHDR: length, b"IHDR", width, height (big-endian), bit depth, colour type.
    if len(data) < 26 or data[12:16] != b"IHDR":
        raise invalid_map(f"{where}: truncated or malformed PNG header")
    width, height = struct.unpack(">II", data[16:24])
    if width == 0 or height == 0:
        raise invalid_map(f"{where}: PNG header says {width} x {height}")
    return ImageHeader("png", width, height)


def _pnm_header(data: bytes, where: str) -> ImageHeader:
    """Width, height (and maxval except for bitmaps), skipping comments; for a binary file, how
    many of the pixel bytes the header promises are missing."""
    kind = data[1:2]
    bitmap = kind in (b"1", b"4")
    name = {b"1": "PBM", b"4": "PBM", b"2": "PGM", b"5": "PGM"}.get(kind, "PPM")
    tokens, end = _pnm_tokens(data, 2 if bitmap else 3, f"{where}: {{}} {name} header")
    width, height = tokens[0], tokens[1]
    maxval = 1 if bitmap else tokens[2]
    if width <= 0 or height <= 0 or not 0 < maxval < 65536:
        raise invalid_map(f"{where}: {name} header says {width} x {height}, maxval {maxval}")
    missing = 0
    if kind in (b"4", b"5", b"6"):
        if kind == b"4":
            need = (width + 7) // 8 * height
        else:
            need = width * height * (1 if maxval < 256 else 2) * (3 if kind == b"6" else 1)
        missing = max(0, need - (len(data) - (end + 1)))
    return ImageHeader("pnm", width, height, missing)


def _pnm_tokens(data: bytes, count: int, problem: str) -> tuple[list[int], int]:
    """The first ``count`` numbers of the header and where they end; ``problem`` is a message
    template ("... {} PGM header")."""
    tokens: list[int] = []
    i = 2
    while len(tokens) < count and i < len(data):
        c = data[i:i + 1]
        if c == b"#":
            while i < len(data) and data[i:i + 1] not in (b"\n", b"\r"):
                i += 1
        elif c.isspace():
            i += 1
        else:
            j = i
            while j < len(data) and j - i < 12 and data[j:j + 1].isdigit():
                j += 1
            if j == i or (j < len(data) and data[j:j + 1].isdigit()):
                raise invalid_map(problem.format("malformed"))
            tokens.append(int(data[i:j]))
            i = j
    if len(tokens) < count:
        raise invalid_map(problem.format("truncated"))
    return tokens, i
