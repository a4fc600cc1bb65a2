"""Methods that keep their light between frames (registry ``light_state``) and
reference twins (registry ``twins``): what the bench and the planner do with them."""
from __future__ import annotations

import argparse

import numpy as np
import pytest

from bench.cli import add_parser, config_from_args
from bench.matrix import runs_on
from bench.planner_rows import timed_on
from volgi.registry import BACKENDS, METHODS, forget_light_state
from volgi.render import render
from volgi.scene_io import scene_from_dict
from volgi.transfer_functions import prepare_medium

KEPT = [n for n, m in METHODS.items() if m.light_state]
TWINNED = [n for n, m in METHODS.items() if m.twins]


def _cfg(*flags):
    p = argparse.ArgumentParser()
    add_parser(p.add_subparsers(dest="command"))
    args = p.parse_args(["bench", *flags])
    args.argv = []
    return config_from_args(args)


def test_the_registry_names_them():
    assert set(KEPT) >= {"diffusion", "photon_grid"} and set(TWINNED) >= {"diffusion"}


@pytest.mark.parametrize("method", TWINNED)
def test_the_quick_preset_leaves_the_twins_out_unless_backends_are_named(method):
    twin = [b for b in METHODS[method].backends if BACKENDS[b].family in METHODS[method].twins]
    fast = [b for b in METHODS[method].backends if b not in twin]
    assert twin and fast
    quick = _cfg("--quick")
    assert not any(runs_on(method, b, quick.twins) for b in twin)
    assert all(runs_on(method, b, quick.twins) for b in fast)
    named = _cfg("--quick", "--backends", *twin)
    assert named.twins and all(runs_on(method, b, named.twins) for b in twin)
    assert all(timed_on(method, b) is False for b in twin)


@pytest.mark.parametrize("method", KEPT)
def test_forgetting_the_light_makes_the_next_frame_solve_again(method):
    """Two frames of one light: the second reuses the kept transport (the
    info says so, as the orbit study reads it); after forget_light_state the
    next frame does not, and gives the same image (the same seed)."""
    from bench.orbit import reused
    sc = scene_from_dict({"volume": {"source": "sphere", "resolution": 12},
                          "medium": {"density_scale": 4.0, "albedo": 0.9},
                          "camera": {"width": 8, "height": 8},
                          "render": {"slices": 16, "light_buffer": 16}}, "kept.toml")
    med = prepare_medium(sc)             # the kept light is keyed on the medium
    forget_light_state()
    first = render(sc, method, "warp-cpu", medium=med)
    again = render(sc, method, "warp-cpu", medium=med)
    forget_light_state()
    fresh = render(sc, method, "warp-cpu", medium=med)
    assert not reused(first.info) and reused(again.info) and not reused(fresh.info)
    np.testing.assert_array_equal(first.image, fresh.image)
