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


def test_an_option_is_in_the_case_key_and_the_render(tmp_path):
    """``--option photon_grid:photons=4096`` names the case and reaches the
    render: fewer photons than the default change the image's error;
    ``render:KEY=VALUE`` is a scene [render] key of every method; an option of a
    method not run is a one-line error."""
    keys = [c.key for c in heldout.STUDY.cases(_args(["--methods", "photon_grid",
                                                      "--option", "photon_grid:photons=4096"]))]
    assert "test03_slab_front/photon_grid+photons=4096" in keys
    errs = []
    for extra in ([], ["--option", "photon_grid:photons=4096"]):
        out = tmp_path / str(len(extra))
        key = "test03_slab_front/photon_grid" + ("+photons=4096" if extra else "")
        argv = ["--out", str(out), "--backend", "warp-cpu", "--methods", "photon_grid",
                "--rival-spp", "", "--only", key, *extra]
        assert bs.main(heldout.STUDY, argv) == 0
        (row,) = json.loads((out / "heldout.json").read_text())["rows"]
        errs.append(row["rel_l2"])
    assert errs[0] != errs[1]
    (case,) = [c for c in heldout.STUDY.cases(_args(["--methods", "photon_grid", "--option",
                                                     "render:light_buffer=64"]))
               if c.key.startswith("test03_slab_front/")]
    assert case.key == "test03_slab_front/photon_grid+render.light_buffer=64"
    assert case.params["render"] == {"light_buffer": 64} and case.params["options"] == {}
    with pytest.raises(ValueError, match="--option: diffusion is not among the methods run"):
        heldout.STUDY.cases(_args(["--methods", "photon_grid", "--option", "diffusion:grid=8"]))


def _args(argv):
    import argparse
    p = argparse.ArgumentParser()
    heldout.STUDY.add_arguments(p)
    return p.parse_args(["--rival-spp", "", *argv])
