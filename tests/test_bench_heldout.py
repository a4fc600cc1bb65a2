"""bench.heldout: the held-out calibration scenes against their committed references."""
from __future__ import annotations

import json

import pytest

from bench import heldout
from bench import study as bs
from volgi.registry import METHODS

CALIBRATION = heldout.REFERENCES.parent


def _calibrated(model: str, scene: str) -> float:
    rows = json.loads((CALIBRATION / f"{model}.json").read_text())["rows"]
    return next(r["after"] for r in rows if r["scene"] == scene)


def test_the_methods_come_from_the_registry():
    ms = heldout.heldout_methods("warp-cpu")
    assert ms and all(METHODS[m].indirect and METHODS[m].is_slicer for m in ms)
    assert "diffusion" in ms and "photon_grid" in ms and "shadowed" not in ms


@pytest.mark.parametrize("scene", ["test03_slab_front", "test09_wax_block_front"])
def test_a_scene_scores_as_the_calibration_recorded(tmp_path, scene):
    """The study's scene and reference are the calibration's: fitted
    two_stream on numpy scores what ``volgi calibrate`` recorded for that
    held-out scene (bench/results/calibration/two_stream.json, rendered by the
    Torch CPU reference in float64; float32 NumPy agrees to 1e-3)."""
    out = tmp_path / "out"
    argv = ["--out", str(out), "--backend", "numpy", "--methods", "two_stream",
            "--rival-spp", "", "--only", f"{scene}/two_stream"]
    assert bs.main(heldout.STUDY, argv) == 0
    (row,) = json.loads((out / "heldout.json").read_text())["rows"]
    assert row["rel_l2"] == pytest.approx(_calibrated("two_stream", scene), abs=1e-3)
    assert 0 < row["noise_floor"] < row["rel_l2"] and row["seconds"] > 0
