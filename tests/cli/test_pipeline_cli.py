"""The whole command-line pipeline on every sample object: simulate the range, select, capture the
selection on the simulated rig, estimate, render, residuals, export; outputs re-opened by independent readers."""

from __future__ import annotations

import json

import numpy as np
import OpenImageIO as oiio
import pytest
import trimesh

from reflectscan.cli import main

OBJECTS = ["duck", "vfold-matte", "vfold-glossy", "vfold-colour", "vase"]


@pytest.mark.parametrize("name", OBJECTS)
def test_pipeline_on_every_sample_object(tmp_path, name, capsys):
    d = tmp_path / name
    assert main(["simulate", name, "--out", str(d), "--size", "64x32", "--lights", "none"]) == 0
    assert main(["select", str(d)]) == 0
    assert main(["scan", "--scanner", f"sim:{name}", "--out", str(d), "--size", "64x32", "--resume"]) == 0
    assert main(["estimate", str(d)]) == 0
    est = json.loads((d / "results" / "estimation.json").read_text())
    assert est["method"] == "refined"      # the default (the paper's form is --method radiosity)
    png = tmp_path / f"{name}.png"
    assert main(["render", str(d), "--light", "0,0,200", "--view", "left", "--size", "64x64", "--out", str(png)]) == 0
    inp = oiio.ImageInput.open(str(png))
    img = inp.read_image(oiio.UINT8)
    inp.close()
    assert img.shape[:2] == (64, 64) and np.count_nonzero(img[..., :3].sum(-1)) > 100   # the object is drawn
    assert main(["residuals", str(d)]) == 0
    assert "rmse" in capsys.readouterr().out.lower()
    for fmt in ("obj", "ply", "glb"):
        out = tmp_path / "export" / f"{name}.{fmt}"
        assert main(["export", str(d), "--format", fmt, "--out", str(out)]) == 0
        mesh = trimesh.load(str(out), force="mesh")
        assert len(mesh.faces) > 50
        assert np.all(np.isfinite(mesh.vertices))
