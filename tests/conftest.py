"""Fixtures shared by every test folder: synthetic sessions and a thread check.

Kept small and generic on purpose; folder-specific fixtures live in the
``conftest.py`` of ``tests/core``, ``tests/hardware`` and ``tests/app``.
"""

from __future__ import annotations

import shutil
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np
import pytest

from core.session import Rig, Session

#: radius (mm) of the synthetic cylinder of :func:`synthetic_points`
CYLINDER_RADIUS = 100.0

#: tests of over ~5 s (``--durations`` of the whole suite on 2 cores), by file under tests/: marked ``slow``
#: here, in one list, so that ``make test-fast`` (``-m "not slow and not gui"``) skips them.  Whole
#: modules that are slow say so themselves (``pytestmark``); tests/test_markers.py checks every name.
SLOW_TESTS: dict[str, tuple[str, ...]] = {
    "core/test_simulator.py": ("test_glossy_bounce_matches_area_integration",
                               "test_interreflection_between_panels_matches_independent_radiosity",
                               "test_noise_and_quantization_are_deterministic",
                               "test_interreflection_brightens_the_crease_only"),
    "core/test_selection.py": ("test_a_larger_normal_window_absorbs_range_noise",),
    "core/test_residuals.py": ("test_residual_grows_near_the_crease_with_a_glossy_bounce",),
    "core/test_sheets.py": ("test_open_two_panel_obj_keeps_its_interreflection",),
    "core/test_reference_estimation.py": ("test_fold_with_unseen_parts_albedo_near_the_crease_within_3_percent",),
    "hardware/test_acquisition.py": ("test_sigkill_leaves_a_resumable_session",),
    "hardware/test_cli_devices.py": ("test_emulate_mover_prints_port_serves_a_driver_and_is_listed",),
    "cli/test_fuzz9_inputs.py": ("test_a_reference_is_copied_without_what_is_no_file_of_it",),
    "cli/test_cli.py": ("test_make_run_script_exits_0_without_a_display",
                        "test_the_installed_script_exits_2_without_a_command"),
    "app/test_estimation.py": ("test_estimation_in_the_window_writes_the_cli_files",),
    "app/test_workflow.py": ("test_simulated_workflow",),
    "app/test_screenshot_cli.py": ("test_screenshot_of_an_estimated_session",),
    "test_markers.py": ("test_the_quick_subset_has_no_slow_and_no_window_test",),
}
#: module fixtures that take over ~5 s to build, by file: every test using one is ``slow``
SLOW_FIXTURES: dict[str, tuple[str, ...]] = {
    "core/test_diffuse.py": ("fold",),
    "core/test_sheets.py": ("sheet",),
    "core/test_relight.py": ("vfold_pair",),
}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark ``slow`` the tests of :data:`SLOW_TESTS` and those using a fixture of :data:`SLOW_FIXTURES`."""
    tests = Path(__file__).parent
    for item in items:
        path = Path(str(item.fspath))
        if not path.is_relative_to(tests):
            continue
        rel = path.relative_to(tests).as_posix()
        name = getattr(item, "originalname", item.name)
        if name in SLOW_TESTS.get(rel, ()) or set(SLOW_FIXTURES.get(rel, ())) & set(item.fixturenames):
            item.add_marker(pytest.mark.slow)


def synthetic_points(rig: Rig, height: int, radius: float = CYLINDER_RADIUS) -> np.ndarray:
    """Range image of a vertical cylinder about the rotation axis.

    Row ``h`` lies at ``y = 100 - 200 h / (H - 1)`` mm (row 0 highest); column
    ``k`` shows the point of the cylinder facing the camera at ``phi_k``.  The
    top and bottom rows, and the first pixel of every third column, are
    invalid (NaN), so that NaN handling is exercised.

    Returns
    -------
    (H, W, 3) float32, mm, world frame.
    """
    phi = np.deg2rad(rig.column_angles_deg)
    y = np.linspace(100.0, -100.0, height)
    pts = np.empty((height, rig.width, 3), dtype=np.float64)
    pts[..., 0] = radius * np.sin(phi)[None, :]
    pts[..., 1] = y[:, None]
    pts[..., 2] = radius * np.cos(phi)[None, :]
    pts[[0, -1]] = np.nan
    pts[1, ::3] = np.nan
    return pts.astype(np.float32)


def lambertian_texture(rig: Rig, points: np.ndarray, light: int,
                       albedo: Sequence[float] = (0.8, 0.5, 0.2)) -> np.ndarray:
    """Direct Lambertian radiance of the cylinder under ``light`` (contract radiometry).

    ``value = I / d^2 * rho / pi * max(N.L, 0)``, N the outward cylinder normal.

    Returns
    -------
    (H, W, 3) float32; NaN where ``points`` is NaN.
    """
    lv, d = rig.light_vectors(points, light)
    n = points.astype(np.float64).copy()
    n[..., 1] = 0.0
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    cos_i = np.clip(np.sum(n * lv, axis=-1), 0.0, None)
    shade = rig.light_intensity / d**2 * cos_i / np.pi
    return (shade[..., None] * np.asarray(albedo)[None, None, :]).astype(np.float32)


@pytest.fixture
def make_session(tmp_path: Path) -> Callable[..., Session]:
    """Factory writing a small valid synthetic session folder under ``tmp_path``.

    ``make_session(name="session", width=32, height=16, lights=(0, 5),
    points=None, textures=None, object_info=...)`` writes the folder with
    ``Session.create``, ``write_range`` and ``add_texture`` on the default rig
    and returns the :class:`Session`.  ``points`` (H, W, 3) and ``textures``
    ({light: (H, W, 3)}) replace the synthetic cylinder and its Lambertian
    textures.
    """

    def factory(name: str = "session", width: int = 32, height: int = 16,
                lights: Sequence[int] = (0, 5), points: np.ndarray | None = None,
                textures: dict[int, np.ndarray] | None = None,
                object_info: dict | None = None) -> Session:
        rig = Rig.load(width=width)
        s = Session.create(tmp_path / name, rig, width, height,
                           object_info or {"name": "cylinder", "source": "tests"})
        pts = synthetic_points(rig, height) if points is None else points
        s.write_range(pts)
        if textures is None:
            textures = {light: lambertian_texture(rig, pts, light) for light in lights}
        for light, img in textures.items():
            s.add_texture(light, img)
        return s

    return factory


@pytest.fixture(scope="module")
def prov_pair(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A 64 x 32 duck estimated (conventional) and a sphere of the same size and rig, not estimated (built once
    per module; tests copy them: :func:`prov_duck`, :func:`prov_copied`)."""
    from core.estimation import estimate_job
    from core.progress import run
    from core.sim import simulate_session
    root = tmp_path_factory.mktemp("prov_pair")
    for name in ("duck", "sphere"):
        simulate_session(root / name, name, size=(64, 32), lights=[2, 27], interreflection=False)
    run(estimate_job(Session.open(root / "duck"), "conventional"))
    return root / "duck", root / "sphere"


@pytest.fixture
def prov_duck(prov_pair: tuple[Path, Path], tmp_path: Path) -> Path:
    """A copy of :func:`prov_pair`'s duck."""
    return Path(shutil.copytree(prov_pair[0], tmp_path / "duck"))


@pytest.fixture
def prov_copied(prov_pair: tuple[Path, Path], tmp_path: Path) -> Path:
    """A copy of :func:`prov_pair`'s sphere holding the duck's results folder as it is."""
    folder = Path(shutil.copytree(prov_pair[1], tmp_path / "sphere"))
    shutil.copytree(prov_pair[0] / "results", folder / "results")
    return folder


@pytest.fixture(autouse=True)
def no_thread_outlives_a_test() -> Iterator[None]:
    """Fail a test that leaves a non-daemon thread running (napari does the same)."""
    before = set(threading.enumerate())
    yield
    left = [t for t in threading.enumerate()
            if t not in before and t.is_alive() and not t.daemon]
    for t in left:
        t.join(timeout=2.0)
    left = [t for t in left if t.is_alive()]
    if left:
        pytest.fail(f"threads still running after the test: {[t.name for t in left]}")


#: the parameter maps of a results or ground-truth folder, with their channels
MAP_CHANNELS = (("albedo", "RGB"), ("specular", "RGB"), ("roughness", "Y"))


def estimated_with_truth(tmp_path_factory: pytest.TempPathFactory, data: Path) -> tuple[Session, dict[str, np.ndarray]]:
    """A copy of the session folder ``data`` estimated (``refined``), and its maps: ``albedo``, ``specular``,
    ``roughness`` (H, W, C) of the results, ``true_*`` of its ground truth, ``status`` (H, W) codes."""
    from PIL import Image

    from core.estimation import estimate_job
    from core.progress import run
    from core.session import images
    root = tmp_path_factory.mktemp(data.name) / "s"
    shutil.copytree(data, root)
    s = Session.open(root)
    run(estimate_job(s, "refined", "results"))
    res, gt = root / "results", root / "ground_truth"
    out = {name: images.read_channels(res / f"{name}.exr", ch) for name, ch in MAP_CHANNELS}
    out |= {f"true_{name}": images.read_channels(gt / f"{name}.exr", ch) for name, ch in MAP_CHANNELS}
    out["status"] = np.asarray(Image.open(res / "specular_status.png"))
    return s, out
