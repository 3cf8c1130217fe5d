"""fuzz13: a code map in another lossless PNG form than ours (a PNG optimiser's, another lab's tool's).

``specular_status.png`` and ``completed_geometry.png`` are one 8-bit channel of codes.  optipng and its kin
store such a channel in 4 or 2 bits a sample, or as palette indices, with or without a ``tRNS`` chunk;
OpenImageIO scales the first to 0..255 (code 4 read as 68) and expands the second to colours: ``info``
refused the optimised map of a valid estimate ("holds code 68", "has 3 channels").
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from core.estimation.maps import result_maps
from core.session import Session
from core.session.results import read_codes
from tests.cli.test_bad_input import one_line_error


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def write_png(path: Path, samples: np.ndarray, depth: int = 8, colour: int = 0, palette: bytes = b"",
              trns: bytes | None = None) -> None:
    """A PNG of ``samples`` (H, W) as ``depth``-bit samples of PNG colour type ``colour`` (0 grey, 3 palette)."""
    rows = []
    for r in samples.astype(np.uint16):
        if depth == 16:
            rows.append(b"\0" + r.astype(">u2").tobytes())
            continue
        per = 8 // depth
        padded = np.zeros(-(-len(r) // per) * per, np.uint16)
        padded[:len(r)] = r
        packed = sum(padded.reshape(-1, per)[:, j] << (depth * (per - 1 - j)) for j in range(per))
        rows.append(b"\0" + packed.astype(np.uint8).tobytes())
    h, w = samples.shape
    data = b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, 0))
    data += _chunk(b"PLTE", palette) if palette else b""
    data += _chunk(b"tRNS", trns) if trns is not None else b""
    path.write_bytes(data + _chunk(b"IDAT", zlib.compress(b"".join(rows))) + _chunk(b"IEND", b""))


#: a palette of five colours, the status preview's (index = code)
COLOURS = bytes([0, 0, 0, 40, 200, 60, 240, 200, 40, 240, 120, 30, 200, 30, 30])

FORMS = {
    "grey, 4 bits": dict(depth=4),
    "grey, 8 bits with tRNS": dict(trns=b"\0\0"),
    "palette, 8 bits": dict(colour=3, palette=COLOURS),
    "palette, 4 bits with tRNS": dict(colour=3, depth=4, palette=COLOURS, trns=b"\0"),
}


@pytest.mark.parametrize("form", FORMS)
def test_a_status_map_in_another_lossless_png_form_reads_as_its_codes(session_copy, cli, form):
    path = session_copy / "results" / "specular_status.png"
    codes = read_codes(path, 32, 16)
    assert codes is not None and set(np.unique(codes)) >= {0, 1}
    write_png(path, codes, **FORMS[form])
    ran = cli(["info", str(session_copy)])
    assert ran.code == 0, ran.err
    assert np.array_equal(result_maps(Session.open(session_copy))["status"], codes)


def test_a_geometry_map_in_two_bits_reads_as_its_codes(session_copy, cli):
    path = session_copy / "results" / "completed_geometry.png"
    codes = read_codes(path, 32, 16)
    assert codes is not None
    write_png(path, codes, depth=2)
    assert cli(["info", str(session_copy)]).code == 0
    assert np.array_equal(read_codes(path, 32, 16), codes)


@pytest.mark.parametrize("form, says", [
    (dict(colour=3, palette=COLOURS[:6] + COLOURS[:9]), "gives two codes one colour"),
    (dict(depth=16), "holds 16-bit samples, expected 8-bit codes"),
    (dict(depth=4, codes=9), "holds code 9 at"),
])
def test_a_status_map_whose_codes_cannot_be_told_is_refused_naming_it(session_copy, cli, form, says):
    path = session_copy / "results" / "specular_status.png"
    codes = read_codes(path, 32, 16)
    assert codes is not None
    form = dict(form)
    if "codes" in form:
        codes = codes.copy()
        codes[0, 0] = form.pop("codes")
    write_png(path, codes, **form)
    code, _, err = cli(["info", str(session_copy)])
    one_line_error(code, err, str(path), says, command="info")
