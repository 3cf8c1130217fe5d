"""One export as a job (progress for a window): a mesh format of ``reflectscan export``, or the maps alone.

Formats: ``obj`` (OBJ + MTL + texture PNGs and the EXR/TIFF maps beside it),
``ply`` (per-vertex maps), ``glb`` (glTF binary, PBR material), ``maps``
(``NAME_<map>.{exr,tif,png}`` and ``NAME_mask.png`` only, :func:`core.export.maps.write_maps`).
"""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Callable, Generator
from pathlib import Path

from core.errors import InvalidInput
from core.export.gltf import write_glb
from core.export.maps import ExportMaps, map_files, write_maps
from core.export.model import build_model, check_output
from core.export.obj import write_obj
from core.export.ply import write_ply
from core.progress import Progress
from core.session import Session, atomic, refuse_session_files
from core.session.stages import clean_stale_stages, make_stage
from core.session.swap import stops_deferred

#: format -> (suffix of the file written, what it holds)
FORMATS = {"obj": (".obj", "Wavefront OBJ + MTL with textures and EXR/TIFF maps"),
           "ply": (".ply", "PLY with per-vertex albedo, Ks and sigma"),
           "glb": (".glb", "glTF binary (PBR metallic-roughness + KHR_materials_specular)"),
           "maps": ("", "parameter maps only: EXR, TIFF and PNG")}
_WRITERS = {"obj": write_obj, "ply": write_ply, "glb": write_glb}


def export_target(folder: str | Path, name: str, fmt: str) -> Path:
    """The file a format writes for ``name`` in ``folder`` (for ``maps``: the stem ``folder/name``)."""
    if fmt not in FORMATS:
        raise InvalidInput(f"unknown export format {fmt!r}: use one of {', '.join(FORMATS)}")
    name, suffix = str(name).strip(), FORMATS[fmt][0]
    if suffix and name.lower().endswith(suffix) and len(name) > len(suffix):
        name = name[:-len(suffix)]       # 'duck.glb' typed for a glb: duck.glb, not duck.glb.glb
    if not name or "/" in name or "\\" in name:
        raise InvalidInput(f"{name!r}: the export name must be a plain file name")
    if name.startswith("."):             # '.', '..': files named '..glb', '...glb', hidden from the user
        raise InvalidInput(f"{name!r}: the export name must not start with '.' (a hidden file): give a name, "
                           f"e.g. duck")
    if any(ord(c) < 32 or ord(c) == 127 for c in name + str(folder)):   # a NUL raised ValueError in the worker
        bad = "the name" if any(ord(c) < 32 or ord(c) == 127 for c in name) else "the folder"
        raise InvalidInput(f"{name!r} in {str(folder)!r}: {bad} holds a control character (a NUL, a line "
                           f"break...): no file of the export may be named so")
    return Path(folder) / f"{name}{suffix}"


def export_files(target: str | Path, fmt: str) -> list[Path]:
    """Every file writing ``fmt`` at ``target`` creates: OBJ its .mtl and maps beside it too, ``maps`` the maps."""
    target = Path(target)
    if fmt == "obj":
        return [target, target.with_suffix(".mtl"), *map_files(target.parent, target.stem)]
    if fmt == "maps":
        return map_files(target.parent, target.name)
    return [target]


def check_names(target: str | Path, fmt: str) -> None:
    """InvalidInput (``--out``) when a file the export writes has a name no file system takes (over 255 bytes:
    an OBJ named with 250 characters wrote its first maps, then failed at ``NAME_albedo16.png``)."""
    for f in export_files(target, fmt):
        size = len(f.name.encode("utf-8", "surrogateescape"))
        if size > atomic.NAME_MAX:
            raise InvalidInput(f"{target}: the export would write {f.name[:30]}...{f.name[-16:]}, a name of "
                               f"{size} bytes (file names take at most {atomic.NAME_MAX}): choose a shorter name",
                               param="out")


def write_staged(write: Callable[[Path], list[Path]], target: str | Path) -> list[Path]:
    """Run ``write(path)`` (a format's writer) into a hidden ``.tmp-export-*`` folder beside ``target``, then move
    each file it wrote beside ``target``; returns the moved files.

    An export is several files (OBJ: the .obj, its .mtl and 13 maps): one that fails (a full disk, Ctrl-C)
    leaves none of its files, and an earlier export it would replace stays whole.  A replaced file keeps its mode.
    What a killed export left in the folder goes first (:func:`clean_stale_stages`).
    """
    target = Path(target)
    made = [q for q in [target.parent, *target.parent.parents] if not os.path.lexists(q)]
    try:
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InvalidInput(f"{target}: cannot create the output folder {target.parent} ({e.strerror})") from None
        clean_stale_stages(target.parent, "export")
        return _write_and_move(write, target)
    except BaseException:
        _remove_made(made)               # a failed export leaves no folder it made either
        raise


def _write_and_move(write: Callable[[Path], list[Path]], target: Path) -> list[Path]:
    """:func:`write_staged` once ``target``'s folder exists: the stage, the writer, the renames."""
    stage = make_stage("export", target.parent, target)
    try:
        written = write(stage / target.name)
        final = [target.parent / f.name for f in written]
        for g in final:                    # before anything is replaced
            atomic.refuse_special(g)
        for f, g in zip(written, final, strict=True):
            if g.is_file() and not g.is_symlink():
                os.chmod(f, g.stat().st_mode & 0o7777)
        with stops_deferred():             # a Ctrl-C among the renames left some new files beside old ones
            for f, g in zip(written, final, strict=True):
                os.replace(f, g)
        return final
    except OSError as e:   # name the file the user asked for, not its staged copy
        if e.filename and Path(str(e.filename)).parent == stage:
            raise type(e)(e.errno, e.strerror, str(target.parent / Path(str(e.filename)).name)) from None
        raise
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _remove_made(made: list[Path]) -> None:
    """Remove the folders an export made (``made``: deepest first), those that are still empty."""
    for q in made:
        with contextlib.suppress(OSError):
            q.rmdir()


def export_job(session: Session, fmt: str, target: str | Path, results: str = "results"
               ) -> Generator[Progress, None, list[Path]]:
    """Job: write ``session``'s model with the ``results`` maps as ``fmt`` at ``target`` (see :func:`export_target`).

    Returns every file written.  Raises InvalidInput (no maps, no mesh, an unwritable folder).
    """
    if fmt not in FORMATS:
        raise InvalidInput(f"unknown export format {fmt!r}: use one of {', '.join(FORMATS)}")
    target = Path(target)
    check_names(target, fmt)
    refuse_session_files(session, target, export_files(target, fmt), option="export to", what="export")
    yield Progress("export: reading maps and mesh", 0, 2)
    try:
        if fmt == "maps":
            check_output(target.with_suffix(".exr"), ".exr", create=False)
            maps = ExportMaps.from_session(session, results)
            yield Progress("export: writing", 1, 2)
            files = write_staged(lambda t: list(write_maps(maps, t.parent, t.name).values()), target)
        else:
            check_output(target, FORMATS[fmt][0], create=False)
            model = build_model(session, results)
            yield Progress("export: writing", 1, 2)
            files = write_staged(lambda t: _WRITERS[fmt](model, t), target)
    except PermissionError as e:
        raise InvalidInput(f"{e.filename}: cannot write ({e.strerror})") from None
    yield Progress("export: done", 2, 2)
    return files
