"""Reading and writing images with OpenImageIO, by channel name.

OpenEXR stores channels sorted by name, so channels are always picked by
name, never by position.  Every write is atomic (:mod:`core.session.atomic`).
"""

from __future__ import annotations

import contextlib
import errno
import functools
import os
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import OpenImageIO as oiio

from core.errors import InvalidInput, InvalidSession
from core.session.atomic import atomic_path
from core.session.jsonio import check_regular_file, missing
from core.textlist import names as text

FLOAT_FORMATS = {"float", "half", "double"}
#: the OpenImageIO format a file of each suffix must hold
FORMAT_OF_SUFFIX = {".exr": "openexr", ".png": "png", ".tif": "tiff", ".tiff": "tiff"}
#: OpenEXR compressions that do not keep every value of R, G, B (and Y) channels: NaN come back as numbers
LOSSY_COMPRESSIONS = ("dwaa", "dwab", "b44", "b44a")


def _text_safe(fn: Callable) -> Callable:
    """A corrupt header whose names are not UTF-8 (the binding cannot decode them) is an InvalidSession too."""
    @functools.wraps(fn)
    def wrapper(path, *args, **kwargs):
        try:
            return fn(path, *args, **kwargs)
        except UnicodeDecodeError:
            raise InvalidSession(path, "is corrupt: its header holds text that is not UTF-8") from None
    return wrapper


def _utf8_name(path: Path) -> str:
    """The name's bytes decoded as UTF-8; a name the locale cannot encode (a manifest's 'é' under LC_ALL=C) as
    it is.  UnicodeError when it is not UTF-8."""
    try:
        return os.fsencode(path).decode("utf-8")
    except UnicodeEncodeError:
        str(path).encode("utf-8")
        return str(path)


def _oiio_path(path: Path, target: Path | None = None) -> str:
    """``path`` as OpenImageIO takes it: UTF-8 text.  A name that is not UTF-8 (Latin-1 bytes from another
    system) made the binding raise a TypeError traceback: InvalidSession (reading) or InvalidInput (writing
    ``target``) naming the file instead."""
    try:       # the name's bytes, as UTF-8: a locale of another encoding (LC_ALL=C without UTF-8 mode) decoded
        text = _utf8_name(path)                    # 'é' as two escaped bytes, which OpenImageIO took for two chars
    except UnicodeError:
        problem = "its name is not valid UTF-8, and OpenImageIO opens only UTF-8 names: rename it"
        if target is not None:
            raise InvalidInput(f"{target}: {problem}") from None
        raise InvalidSession(path, problem) from None
    return text


def _reason(message: str, path: Path, default: str = "unknown format") -> str:
    """An OpenImageIO error message as one short line, without the path repeated, each of its lines once (a cut
    EXR header said 'End of file attempting to read header' twice, then 'Unable to extract header byte')."""
    text = message.replace(f" ({path})", "").replace(str(path), "")
    lines = dict.fromkeys(" ".join(line.split()) for line in text.splitlines())
    return "; ".join(line for line in lines if line) or default


@_text_safe
def image_header(path: str | Path) -> oiio.ImageSpec:
    """The spec of an image file, or :class:`InvalidSession` naming the file."""
    path = Path(path)
    if not os.path.lexists(path):
        raise InvalidSession(path, missing("image file", path))
    check_regular_file(path, "image file")
    inp = oiio.ImageInput.open(_oiio_path(path))
    if inp is None:
        raise InvalidSession(path, f"not a readable image ({_reason(oiio.geterror(), path)})")
    try:
        fmt = inp.format_name()
        expected = FORMAT_OF_SUFFIX.get(path.suffix.lower())
        if expected is not None and fmt != expected:
            raise InvalidSession(path, f"is a {fmt} file named {path.suffix}: expected {expected} data")
        spec = inp.spec()
        _check_one_flat_image(path, inp, spec)
        return spec
    finally:
        inp.close()


def _check_one_flat_image(path: Path, inp: Any, spec: oiio.ImageSpec) -> None:
    """Refuse a deep image (several samples per pixel: read flat, every pixel came back NaN or 0, refused as
    "NaN in only some of X, Y, Z"), a multi-part one (only its first part was read; other tools may read
    another) and one whose data window is not its whole display window at (0, 0) (its pixels were taken as
    the image from (0, 0): shifted against the range by the offset, while other tools place them right)."""
    if spec.deep:
        raise InvalidSession(path, "is a deep image (a list of samples per pixel): expected one value per pixel")
    if inp.seek_subimage(1, 0):
        raise InvalidSession(path, "holds more than one image (a multi-part file): expected a single image")
    window = (spec.x, spec.y, spec.full_x, spec.full_y, spec.full_width, spec.full_height)
    if window != (0, 0, 0, 0, spec.width, spec.height):
        raise InvalidSession(path, f"its {spec.width}x{spec.height} pixels lie at ({spec.x}, {spec.y}) in a "
                                   f"{spec.full_width}x{spec.full_height} image at ({spec.full_x}, {spec.full_y}) "
                                   f"(a cropped or shifted data window): expected the whole image at (0, 0)")


def not_a_file(path: str | Path) -> str | None:
    """Why ``path`` is there but not a file to read, as ``NAME is ...`` (a link to nothing, a FIFO, a folder), or
    None when it is a regular file or absent: a parameter map that is such was read as no map, silently."""
    path = Path(path)
    if path.is_symlink() and not path.exists():
        return f"{path.name} is a link that leads nowhere (a loop or a missing target)"
    if path.exists() and not path.is_file():
        return f"{path.name} is not a regular file"
    return None


def lossy_hint(path: str | Path) -> str:
    """`` (... lossy ...)`` when ``path`` is an EXR stored with a lossy compression, else ``""``.

    Appended to a refusal of its NaN pixels: such a file cannot keep them (``docs/session_format.md``).
    """
    try:
        comp = str(image_header(path).getattribute("compression") or "")
    except InvalidSession:
        return ""
    if comp.split(":")[0].lower() not in LOSSY_COMPRESSIONS:
        return ""
    return f" (the file is {comp}-compressed, which is lossy and does not keep NaN: write it with zip or piz)"


@_text_safe
def check_header(path: str | Path, channels: Sequence[str], width: int, height: int) -> oiio.ImageSpec:
    """Check size, channel names and float pixel type of an image file.

    Raises
    ------
    InvalidSession naming the file and the first problem found.
    """
    spec = image_header(path)
    names = list(spec.channelnames)
    missing = [c for c in channels if c not in names]
    if missing:
        raise InvalidSession(path, f"has channels {text(names)}, expected {text(channels)} (missing {text(missing)})")
    if (spec.width, spec.height) != (width, height):
        raise InvalidSession(path, f"is {spec.width}x{spec.height} pixels, the manifest says {width}x{height}")
    fmts = {str(spec.channelformat(names.index(c))) for c in channels}
    if not fmts <= FLOAT_FORMATS:
        raise InvalidSession(path, f"holds {text(sorted(fmts))} pixel data, expected float (half or 32-bit)")
    return spec


@_text_safe
def read_channels(path: str | Path, channels: Sequence[str], size: tuple[int, int] | None = None) -> np.ndarray:
    """Read the named channels of an image; ``size`` = (W, H) it must have, when given.

    Returns
    -------
    (H, W, len(channels)) float32, top row first.
    """
    path = check_regular_file(path, "image file")
    data, names = _read_pixels(path, oiio.FLOAT)
    data = np.asarray(data, dtype=np.float32)
    if data.ndim == 2:
        data = data[:, :, None]
    if size is not None and data.shape[:2] != (size[1], size[0]):   # its header was checked: it changed since
        raise InvalidSession(path, f"is now {data.shape[1]}x{data.shape[0]} pixels, the manifest says "
                                   f"{size[0]}x{size[1]} (the file was replaced while the session was open?)")
    try:
        idx = [names.index(c) for c in channels]
    except ValueError:
        raise InvalidSession(path, f"has channels {text(names)}, expected {text(channels)}") from None
    return np.ascontiguousarray(data[:, :, idx])


def write_exr(path: str | Path, image: np.ndarray, channels: Sequence[str],
              attributes: dict[str, str] | None = None, *, before_rename: Callable[[Path], None] | None = None) -> None:
    """Write a float32 OpenEXR image atomically.

    Parameters
    ----------
    image : (H, W, C) or (H, W) float.
    channels : C channel names.
    before_rename : called with the temporary file, written whole and read back, before it is renamed into place.
    """
    img = np.asarray(image, dtype=np.float32)
    if img.ndim == 2:
        img = img[:, :, None]
    h, w, c = img.shape
    if c != len(channels):
        raise ValueError(f"{c} channels given but {len(channels)} names")
    spec = oiio.ImageSpec(w, h, c, oiio.FLOAT)
    spec.channelnames = tuple(channels)
    spec.attribute("compression", "zip")
    spec.attribute("DateTime", "")   # no write time in the header: the same pixels give the same bytes
    for k, v in (attributes or {}).items():
        spec.attribute(k, v)
    _write(path, np.ascontiguousarray(img), spec, before_rename)


def write_float(path: str | Path, image: np.ndarray) -> None:
    """Write float32 pixels atomically in the format the suffix names (e.g. ``.tif``).

    Parameters
    ----------
    image : (H, W) or (H, W, C) float.
    """
    img = np.asarray(image, dtype=np.float32)
    if img.ndim == 2:
        img = img[:, :, None]
    h, w, c = img.shape
    _write(path, np.ascontiguousarray(img), oiio.ImageSpec(w, h, c, oiio.FLOAT))


def write_png(path: str | Path, image: np.ndarray) -> None:
    """Write an 8-bit PNG atomically; ``image`` is (H, W), (H, W, 1), (H, W, 3) or (H, W, 4) uint8."""
    _write_int(path, image, np.uint8, oiio.UINT8)


def write_png16(path: str | Path, image: np.ndarray) -> None:
    """Write a 16-bit PNG atomically; ``image`` is (H, W) or (H, W, C) uint16."""
    _write_int(path, image, np.uint16, oiio.UINT16)


def _write_int(path: str | Path, image: np.ndarray, dtype: type, kind: Any) -> None:
    """Write integer pixels of exactly ``dtype`` (ValueError otherwise) as OIIO type ``kind``."""
    img = np.asarray(image)
    if img.dtype != dtype:
        raise ValueError(f"{'write_png' if dtype is np.uint8 else 'write_png16'} takes {np.dtype(dtype).name} data")
    if img.ndim == 2:
        img = img[:, :, None]
    h, w, c = img.shape
    _write(path, np.ascontiguousarray(img), oiio.ImageSpec(w, h, c, kind))


def _read_pixels(path: Path, kind: Any) -> tuple[Any, list[str]]:
    """The pixels of ``path`` as OIIO type ``kind`` and the channel names; InvalidSession naming what failed."""
    inp = oiio.ImageInput.open(_oiio_path(path))
    if inp is None:
        raise InvalidSession(path, f"not a readable image ({_reason(oiio.geterror(), path)})")
    try:
        names = list(inp.spec().channelnames)
        data = inp.read_image(kind)
        failure = inp.geterror() if data is None else ""
    finally:
        inp.close()
    if data is None:
        raise InvalidSession(path, "pixel data could not be read (truncated or corrupt file: "
                                   f"{_reason(failure, path, 'no reason given')})")
    return data, names


@_text_safe
def read_uint8(path: str | Path) -> np.ndarray:
    """Read an 8-bit image as (H, W, C) uint8 without normalisation."""
    path = check_regular_file(path, "image file")
    data, _ = _read_pixels(path, oiio.UINT8)
    data = np.asarray(data)
    return data[:, :, None] if data.ndim == 2 else data


def _write(path: str | Path, img: np.ndarray, spec: oiio.ImageSpec,
           before_rename: Callable[[Path], None] | None = None) -> None:
    path = Path(path)
    with atomic_path(path) as tmp:
        name = _oiio_path(tmp, path)
        out = oiio.ImageOutput.create(name)
        if out is None:
            raise OSError(f"{path}: cannot create image writer ({_reason(oiio.geterror(), tmp)})")
        try:
            if not out.open(name, spec):
                raise OSError(f"{path}: cannot open for writing ({_reason(out.geterror(), tmp)})")
            failure = "" if out.write_image(img) else "write failed"
            failure = out.geterror() or failure
        finally:
            closed = out.close()     # (TIFF's close logs a harmless Exif error: only its result counts)
        failure = failure or ("" if closed else "closing the file failed") or _unreadable(tmp)
        if failure:
            raise _write_failure(path, tmp, failure)
        if before_rename is not None:
            before_rename(tmp)


def _unreadable(path: Path) -> str:
    """Why the image just written at ``path`` does not read back whole ("" when it does).

    A short write (a full disk, a file-size limit) is only logged by OpenImageIO's PNG writer (its
    write_image still says True), and one in the last buffer, flushed when the file closes, is not
    reported by any writer: the file is read back instead (a PNG by its chunks: libpng would print
    its complaint on stderr).
    """
    if path.suffix.lower() == ".png":
        return _png_problem(path.read_bytes())
    inp = oiio.ImageInput.open(_oiio_path(path))
    if inp is None:
        return oiio.geterror() or "the file written does not read back"
    try:
        spec = inp.spec()
        for y in range(spec.y, spec.y + spec.height, 256):      # in bands: a 8192 x 8192 render is 800 MB
            end = min(y + 256, spec.y + spec.height)
            if inp.read_scanlines(0, 0, y, end, 0, 0, spec.nchannels) is None:
                return inp.geterror() or "the file written does not read back"
        return ""
    finally:
        inp.close()


def _png_problem(data: bytes) -> str:
    """"" for a whole PNG (signature, chunks with their CRC, IEND at the end), else what is wrong."""
    if not data.startswith(b"\x89PNG\r\n\x1a\n"):
        return "the file written is no PNG"
    pos = 8
    while pos + 12 <= len(data):
        n = int.from_bytes(data[pos:pos + 4], "big")
        end = pos + 12 + n
        if end > len(data):
            break
        if zlib.crc32(data[pos + 4:pos + 8 + n]) != int.from_bytes(data[pos + 8 + n:end], "big"):
            return "a chunk of the file written is damaged"
        if data[pos + 4:pos + 8] == b"IEND":
            return "" if end == len(data) else "the file written goes on after its end"
        pos = end
    return "the file written is cut short"


def _write_failure(path: Path, tmp: Path, message: str) -> OSError:
    """The OSError for a failed image write: ENOSPC when the disk is full, else the writer's first line."""
    with contextlib.suppress(OSError):
        st = os.statvfs(tmp.parent)
        if st.f_bavail * st.f_frsize < 1 << 20:
            return OSError(errno.ENOSPC, f"cannot write: {os.strerror(errno.ENOSPC)}", str(path))
    lines = message.replace(f'"{tmp}"', "the file").strip().splitlines()
    first = _reason(lines[0] if lines else "", tmp, "no reason given")
    return OSError(errno.EIO, f"write failed: {first}", str(path))
