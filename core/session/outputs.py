"""Outputs a user names (a rendering, a screenshot, an export's files) kept off the session's own files."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from core.errors import InvalidInput
from core.session.folder import Session
from core.session.lock import STALE_PREFIXES
from core.session.results import RESERVED


def _resolved(path: Path, option: str) -> Path:
    try:
        return path.resolve()
    except (RuntimeError, OSError):      # a symbolic link loop (RuntimeError before Python 3.13)
        raise InvalidInput(f"{option} {path}: is a symbolic link that loops back on itself") from None


def refuse_session_files(session: Session, out: str | Path, files: Iterable[str | Path] | None = None,
                         option: str = "--out", what: str = "rendering") -> None:
    """:class:`InvalidInput` naming ``option`` and ``out`` when ``out`` (or any of ``files``, what writing ``out``
    creates: an OBJ's MTL and maps beside it) is one of the session's own files, its range and textures (wherever
    the manifest puts them), or lies in one of its own folders (``what`` is written there: the rendering, the
    screenshot, the export).

    The session's own folders are textures/, ground_truth/, selection/, cache/ and every results folder (maps,
    specular_status.png, completed_geometry.png, previews, residuals).
    """
    own = {session.path_of(session.manifest["range"]).resolve()}
    own |= {session.path_of(e["file"]).resolve() for e in session.manifest.get("textures", [])}
    root = session.root.resolve()
    for f in [Path(out), *(Path(f) for f in files or ())]:
        target = _resolved(f, option)
        if target in own:
            mine = "that is" if f == Path(out) else f"it would write {f.name}, which is"
            raise InvalidInput(f"{option} {out}: {mine} one of the session's own images; write the {what} elsewhere")
        if target.is_relative_to(root) and target.relative_to(root).parts[0].startswith(STALE_PREFIXES):
            raise InvalidInput(f"{option} {out}: {target.relative_to(root).parts[0]} is named as a writer's "
                               f"temporary (.tmp-*, .old-*), which the session's next writer removes: "
                               f"write the {what} under another name")
        if target.parent != root and target.is_relative_to(root):
            top = target.relative_to(root).parts[0]
            if (top in RESERVED or top in session.result_folders()
                    or (root / top / "estimation.json").is_file()):
                raise InvalidInput(f"{option} {out}: {top}/ holds the session's own images and files; "
                                   f"write the {what} elsewhere")
