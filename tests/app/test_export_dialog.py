"""The export dialog: each format written in a worker, re-read, and equal to ``reflectscan export``'s files."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import OpenImageIO as oiio
import pytest
import trimesh

from core.export import ExportMaps, build_model
from core.session import Session, read_channels
from reflectscan.cli import main as cli
from tests.app.test_relight_view import estimated  # noqa: F401  (module fixture: an estimated duck)
from tests.app.test_workflow import open_wait, wait_job


def read_float(path: Path) -> np.ndarray:
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    a = inp.read_image(oiio.FLOAT)
    inp.close()
    return np.asarray(a)


def run_export(qtbot: Any, win: Any, fmt: str, folder: Path) -> Any:
    dlg = win.export_dialog()
    qtbot.addWidget(dlg)
    dlg.set_format(fmt)
    dlg.folder.setText(str(folder))
    dlg.name.setText("duck")
    wait_job(qtbot, win, "export", dlg.export_button.click)
    assert dlg.progress.value() == dlg.progress.maximum() == 2
    assert dlg.files and dlg.open_button.isEnabled(), dlg.log.toPlainText()
    return dlg


@pytest.mark.parametrize("fmt", ["obj", "ply", "glb"])
def test_each_mesh_format_from_the_dialog_equals_the_cli_and_reads_back(qtbot: Any, make_window: Any, tmp_path: Path,
                                                                        estimated: Session, fmt: str) -> None:  # noqa: F811
    win = make_window()
    assert open_wait(qtbot, win, estimated.root)
    dlg = run_export(qtbot, win, fmt, tmp_path / "gui")
    out = tmp_path / "gui" / f"duck.{fmt}"
    assert out in dlg.files and all(f.is_file() for f in dlg.files)
    assert cli(["export", str(estimated.root), "--format", fmt, "--out", str(tmp_path / "cli" / f"duck.{fmt}")]) == 0
    cli_files = sorted(p.name for p in (tmp_path / "cli").iterdir())
    assert sorted(f.name for f in dlg.files) == cli_files
    for name in cli_files:                                          # the same files as the CLI's
        gui_file, cli_file = tmp_path / "gui" / name, tmp_path / "cli" / name
        if gui_file.suffix in (".exr", ".tif"):                     # same pixels (OpenImageIO's header may vary)
            np.testing.assert_array_equal(read_float(gui_file), read_float(cli_file), err_msg=name)
        else:                                                       # same bytes
            assert gui_file.read_bytes() == cli_file.read_bytes(), name
    model = build_model(estimated, "results")
    loaded = trimesh.load(out, process=False, force="mesh")
    scale = 1000.0 if fmt == "glb" else 1.0                         # glTF is in metres
    pos = model.atlas.positions
    np.testing.assert_allclose(loaded.bounds * scale, [pos.min(0), pos.max(0)], atol=1e-2)
    assert len(loaded.faces) == len(model.atlas.faces)
    # open folder: the folder of the files written
    opened: list[Any] = []
    dlg.open_url = opened.append
    dlg.open_button.click()
    assert [Path(u.toLocalFile()) for u in opened] == [tmp_path / "gui"]


def test_maps_only_from_the_dialog(qtbot: Any, make_window: Any, tmp_path: Path, estimated: Session) -> None:  # noqa: F811
    win = make_window()
    assert open_wait(qtbot, win, estimated.root)
    dlg = run_export(qtbot, win, "maps", tmp_path / "maps")
    names = sorted(f.name for f in dlg.files)
    assert {"duck_albedo.exr", "duck_albedo.tif", "duck_specular.exr", "duck_roughness.tif",
            "duck_mask.png"} <= set(names)
    maps = ExportMaps.from_session(estimated, "results")
    np.testing.assert_array_equal(read_channels(tmp_path / "maps" / "duck_albedo.exr", ("R", "G", "B")), maps.albedo)
    np.testing.assert_array_equal(read_channels(tmp_path / "maps" / "duck_roughness.exr", ("Y",))[..., 0],
                                  maps.roughness)
    assert not any(f.suffix in (".obj", ".ply", ".glb") for f in dlg.files)


def test_a_bad_name_is_one_message_and_the_dialog_stays(qtbot: Any, make_window: Any, tmp_path: Path,
                                                        estimated: Session) -> None:  # noqa: F811
    win = make_window()
    assert open_wait(qtbot, win, estimated.root)
    dlg = win.export_dialog()
    qtbot.addWidget(dlg)
    dlg.folder.setText(str(tmp_path))
    dlg.name.setText("a/b")
    dlg.export_button.click()
    assert not win.jobs.busy("export") and dlg.files == []
    assert dlg.log.toPlainText().count("error:") == 1 and "plain file name" in dlg.log.toPlainText()
    assert dlg.isVisible() and dlg.export_button.isEnabled()


def test_an_export_over_existing_files_asks_and_keeps_them_on_no(qtbot: Any, make_window: Any, tmp_path: Path,
                                                                 estimated: Session) -> None:  # noqa: F811
    """The user's files beside the export (x.mtl, x_albedo.png, ...) were written over without a word;
    now the dialog asks, names them, and keeps them unless the answer is yes."""
    win = make_window()
    assert open_wait(qtbot, win, estimated.root)
    out = tmp_path / "mine"
    out.mkdir()
    mine = out / "duck.mtl"
    mine.write_text("my own material\n")
    dlg = win.export_dialog()
    qtbot.addWidget(dlg)
    dlg.set_format("obj")
    dlg.folder.setText(str(out))
    dlg.name.setText("duck")
    asked: list = []
    dlg.confirm_replace = lambda files: asked.append(files) or False
    dlg.export_button.click()
    assert asked and mine in asked[0] and not win.jobs.busy("export")
    assert mine.read_text() == "my own material\n" and not (out / "duck.obj").exists()
    assert "would be replaced" in dlg.log.toPlainText() and dlg.export_button.isEnabled()
    dlg.confirm_replace = lambda files: True
    wait_job(qtbot, win, "export", dlg.export_button.click)
    assert (out / "duck.obj").is_file() and mine.read_text() != "my own material\n"


def test_an_empty_folder_is_refused_and_a_relative_one_is_inside_the_session(qtbot: Any, make_window: Any,
                                                                            tmp_path: Path, monkeypatch: Any,
                                                                            estimated: Session) -> None:  # noqa: F811
    """An empty (or blank) folder field exported into the process's working folder, wherever the window was
    started from ('   ' made a folder named three spaces there); a relative one went there too."""
    import shutil
    folder = tmp_path / "s"
    shutil.copytree(estimated.root, folder)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    win = make_window()
    assert open_wait(qtbot, win, folder)
    dlg = win.export_dialog()
    qtbot.addWidget(dlg)
    dlg.set_format("ply")
    dlg.name.setText("duck")
    for text in ("", "   "):
        dlg.folder.setText(text)
        dlg.export_button.click()
        assert not win.jobs.busy("export") and dlg.files == []
    assert dlg.log.toPlainText().count("error: no output folder") == 2 and dlg.export_button.isEnabled()
    dlg.folder.setText("out")
    wait_job(qtbot, win, "export", dlg.export_button.click)
    assert dlg.files == [folder / "out" / "duck.ply"] and dlg.output_folder() == folder / "out"
    assert list(cwd.iterdir()) == []


def test_a_full_disk_during_an_export_is_one_message_and_leaves_no_file(qtbot: Any, make_window: Any, tmp_path: Path,
                                                                        estimated: Session,  # noqa: F811
                                                                        monkeypatch: Any) -> None:
    """The disk fills after the OBJ's first files: the log says which file in the user's terms (it said
    "Unexpected error"-style "[Errno 28] ... '.tmp-export-x/duck.obj'"), and none of the export's files stay."""
    import errno

    from core.export import job

    def fill_disk(model: Any, target: Path) -> list[Path]:
        (target.parent / "duck_albedo.png").write_bytes(b"half")
        raise OSError(errno.ENOSPC, "cannot write: No space left on device", str(target))

    monkeypatch.setitem(job._WRITERS, "obj", fill_disk)
    win = make_window()
    assert open_wait(qtbot, win, estimated.root)
    dlg = win.export_dialog()
    qtbot.addWidget(dlg)
    dlg.set_format("obj")
    dlg.folder.setText(str(tmp_path / "out"))
    dlg.name.setText("duck")
    wait_job(qtbot, win, "export", dlg.export_button.click)
    log = dlg.log.toPlainText()
    assert log.count("error:") == 1 and f"{tmp_path / 'out' / 'duck.obj'}: cannot write: No space left" in log, log
    assert not (tmp_path / "out").exists() and dlg.files == []      # nor the folder it made (fuzz12)
    assert dlg.isVisible() and dlg.export_button.isEnabled()


def test_the_dialog_opened_again_after_an_estimation_offers_its_maps(qtbot: Any, make_window: Any,
                                                                      tmp_path: Path) -> None:
    """Opened before the estimation ('no parameter maps yet', Export disabled), closed, and opened again after
    it: the dialog (kept per session) had kept its empty list; it reads the folders again, the name typed stays."""
    import shutil

    from core.estimation import estimate_job
    from core.progress import run
    from tests.app.test_estimation import simulate
    folder = simulate(tmp_path / "duck", size=(64, 32))
    shutil.rmtree(folder / "ground_truth")
    win = make_window(None, None)
    assert open_wait(qtbot, win, folder)
    dlg = win.export_dialog()
    assert dlg.results.count() == 0 and not dlg.export_button.isEnabled() and "no parameter maps" in dlg.hint.text()
    dlg.name.setText("my_duck")
    dlg.close()
    run(estimate_job(Session.open(folder), "conventional"))      # as the window's Estimate writes results/
    assert win.export_dialog() is dlg
    qtbot.waitUntil(lambda: dlg.export_button.isEnabled(), timeout=20000)
    assert dlg.results.currentData() == "results" and dlg.name.text() == "my_duck"
    assert "no parameter maps" not in dlg.hint.text()
