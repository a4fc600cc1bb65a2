"""Bench presets (``--quick``, ``--full``) and the tables the run matrix reads.

The default (neither flag) answers a user's question on the user's own scene:
which method, at which setting, for a budget of relative error. It runs every
mode and the rival on the fastest backend here (``warp``: CUDA if present, else
Warp's CPU device), sweeping each method's cost knob (:data:`COST_KNOBS`: the
first key its registry entry sweeps, slices or spp, at :data:`DEFAULT_SWEEP`),
against a reference converged to a stated noise floor (:data:`DEFAULT_REF_ERROR`,
a third of the smallest budget it resolves); peers run only when named.

``--quick`` is the README's main job: every mode and the rival (the path
tracer at a few samples per pixel, with and without OIDN), three built-in
scenes, small images and volumes, a path-traced reference with its standard
error shown; it finishes in under two minutes on a 2-core machine without a
GPU. ``--full`` is the GPU run: every scene, every backend, the whole sweep.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

from measure.metrics import ERROR_TARGETS
from volgi.registry import BACKENDS, GROUND_TRUTH_METHODS, METHODS, SLICER_METHODS, WARP_BACKENDS

from .peers import PEERS
from .recommend import REF_ERROR_FACTOR  # the floor over the smallest budget it resolves

#: The rendering modes (the slicers), in the seed's ladder order.
MODES = SLICER_METHODS
#: The rival row family: the Monte Carlo methods whose image is set by the
#: samples per pixel (``pathtrace`` raw and ``pathtrace_oidn`` denoised), run at
#: a few spp as a user trading speed for accuracy would, and scored against the
#: converged ``pathtrace`` reference like any approximation.
RIVALS = tuple(n for n, m in METHODS.items() if m.full_transport and "spp" in m.sweep)
#: Samples per pixel of the rival rows (the issue's low sample counts).
RIVAL_SPP = (1, 2, 4, 8, 16, 64)
#: Ground truths.
REFERENCES = GROUND_TRUTH_METHODS
#: Backend of the ground truths: their family's backend that picks the device
#: present (``warp``: CUDA if there is one, else CPU).
REFERENCE_BACKEND = next(n for n, b in BACKENDS.items()
                         if b.device == "auto" and all(b.family in METHODS[m].entry
                                                      for m in REFERENCES))
#: The reference each mode and peer is measured against first (every one is also
#: measured against ``pathtrace``): :attr:`volgi.registry.MethodInfo.reference`
#: and :attr:`bench.peers.PeerInfo.reference`. ``emission_absorption`` is
#: measured against the exact ray marcher: equal for a scene that does not
#: scatter, otherwise the gap is the light transport it leaves out.
PRIMARY_REFERENCE = {**{m.name: m.reference for m in METHODS.values()},
                     **{p.name: p.reference for p in PEERS.values()}}
#: Backends in report order: every backend with a fixed device (``warp``, which
#: picks one, renders the references).
ALL_BACKENDS = tuple(n for n, b in BACKENDS.items() if b.device != "auto")
#: Which sweep keys matter to which methods/backends: a key is dropped from a
#: run's settings where it does not apply, and identical runs are merged.
#: From :attr:`volgi.registry.MethodInfo.sweep`: key -> the methods it changes.
SWEEP_METHODS = {k: tuple(m.name for m in METHODS.values() if k in m.sweep)
                 for k in dict.fromkeys(k for m in METHODS.values() for k in m.sweep)}
#: Render keys only the Warp slicer kernels read (the CPU reference samples one
#: way, in one precision; the path tracers read neither): key -> the backends it
#: changes.
SWEEP_BACKENDS = {"sampler": WARP_BACKENDS, "precision": WARP_BACKENDS}
#: The sweep of ``--full`` (the issue's example).
FULL_SWEEP = {
    "slices": (64, 128, 256, 512),
    "taps": (1, 4, 8),
    "light_buffer": (128, 256, 512),
    "sampler": ("texture", "array"),
    "precision": ("float32", "float16"),
    "spp": RIVAL_SPP,
}
#: Each method's cost knob: the first render key its registry entry sweeps
#: (:attr:`volgi.registry.MethodInfo.sweep`): ``slices`` for the slicers,
#: ``spp`` for the path tracers.
COST_KNOBS = {m.name: m.sweep[0] for m in METHODS.values() if m.sweep}
#: The values the default run gives each cost knob (slices 32 to 256; the rival
#: from 1 spp to 256, where the raw path tracer's own noise falls to a few per cent).
KNOB_VALUES = {"slices": (32, 64, 128, 256), "spp": (1, 4, 16, 64, 256)}
#: The default run's sweep: every cost knob of :data:`MODES` and :data:`RIVALS`.
DEFAULT_SWEEP = {k: KNOB_VALUES[k] for k in dict.fromkeys(COST_KNOBS[m] for m in MODES + RIVALS
                                                           if m in COST_KNOBS)}
#: The smallest budget (relative L2 against the path tracer) the default run
#: resolves: its reference's noise floor is at most a third of it.
RESOLVED_TARGET = 0.05
#: The default run's reference target: the noise floor ``pathtrace`` converges to.
DEFAULT_REF_ERROR = math.floor(1e4 * REF_ERROR_FACTOR * min(
    t for t in ERROR_TARGETS if t >= RESOLVED_TARGET)) / 1e4   # 0.0166: at most a third of 5 %
#: Most samples per pixel of a converging reference (it stops there, its floor
#: then stated beside every result).
DEFAULT_REF_MAX_SPP = 65536
#: Built-in scenes ``--quick`` prefers, in order (the first ``max_scenes`` found).
QUICK_SCENES = ("cloud", "sphere", "wax_back", "head", "slab", "wax_front", "frog")


@dataclass(frozen=True)
class Preset:
    """A named bench configuration; every field can be overridden on the CLI.

    Attributes
    ----------
    scenes : tuple of str
        Scene names or paths; empty means the built-ins (see ``max_scenes``).
    max_scenes : int or None
        How many built-ins to take when ``scenes`` is empty (None: all).
    methods, backends : tuple of str
    sweep : dict
        Render key -> values (see :data:`SWEEP_METHODS`).
    sweep_mode : str
        ``product`` (every combination) or ``axes`` (one key at a time around
        the first values).
    fixed : dict
        Render keys set on every scene before anything runs (part of its hash).
    repeat : int
        Timed repeats after the warm-up.
    max_repeat_s : float or None
        Stop repeating once the timed calls of a run have taken this long
        (None: always ``repeat``).
    width, height : int or None
        Image size override.
    volume_max : int or None
        Longest voxel side after the resolution override.
    ref_spp : int
        Samples per pixel of the path-traced reference; with ``ref_error``,
        the most it may take.
    ref_error : float or None
        The noise floor the reference converges to (relative L2 of its standard
        error; :func:`measure.reference_cache.converged_reference`); None: a
        fixed ``ref_spp``.
    ref_max_depth : int or None
    peers : tuple of str
        ``vtk``, ``mitsuba``.
    features_check : bool
        Also time the full pipeline (``features=full_features()``).
    features_backends : tuple of str or None
        Backends the full-pipeline comparison runs on (None: all).
    backend_sweep : dict
        Backend -> {key: values} replacing those sweep keys on that backend (a
        slow backend can run fewer settings).
    threads : int or None
        ``torch.set_num_threads`` for the run (None: Torch's default).
    twins : bool
        Also time the reference twins (:attr:`volgi.registry.MethodInfo.twins`);
        naming ``--backends`` turns this on.
    """

    name: str
    scenes: tuple = ()
    max_scenes: Optional[int] = None
    methods: tuple = MODES
    backends: tuple = ALL_BACKENDS
    sweep: dict = field(default_factory=dict)
    sweep_mode: str = "product"
    fixed: dict = field(default_factory=dict)
    repeat: int = 3
    max_repeat_s: Optional[float] = None
    width: Optional[int] = None
    height: Optional[int] = None
    volume_max: Optional[int] = None
    ref_spp: int = 64
    ref_error: Optional[float] = None
    ref_max_depth: Optional[int] = None
    peers: tuple = ()
    features_check: bool = True
    features_backends: Optional[tuple] = None
    backend_sweep: dict = field(default_factory=dict)
    threads: Optional[int] = None
    twins: bool = True


# The quick preset fits in two minutes of this 2-core Xeon's CPU time (the
# bench is single-threaded: its CPU time is its wall time on an idle machine).
# Measured (user + sys CPU seconds of `make bench-quick`): 84 s before the
# rival, 126 s with it and the two light models added since (octaves,
# multiple_ec), of which the rival's 36 rows take about 8 s (64 spp is 5 s of
# it), the new modes about 28 s, Torch's rows about 40 s. So:
# - the rival keeps all six sample counts on every scene (warp-cpu, the only
#   backend here the path tracers run on): 64 spp is the one point where the
#   raw path tracer's error (0.15-0.23) stands well above the reference's
#   noise floor and still falls as 1/sqrt(spp);
# - Torch, which runs the CPU reference's code and gives NumPy's errors to
#   three digits or more, is timed at one slice count (64) and has no
#   full-pipeline twin (NumPy and warp-cpu show what planning saves);
# - the 3-D methods' reference twins are left out: on NumPy and Torch a
#   diffusion frame takes 5-10 s (a frame of a new light, which is what the
#   bench times), 36 of them were four minutes.
QUICK = Preset(
    name="quick",
    max_scenes=3,
    methods=MODES + RIVALS,
    backends=("numpy", "torch", "warp-cpu"),
    sweep={"slices": (32, 64, 128), "spp": RIVAL_SPP},
    backend_sweep={"torch": {"slices": (64,)}},
    features_backends=("numpy", "warp-cpu"),
    twins=False,
    threads=1,  # steady Torch timings on a shared 2-core machine (--threads overrides)
    fixed={"light_buffer": 64, "taps": 4},
    repeat=2,
    width=96,
    height=96,
    volume_max=64,
    ref_spp=1024,
    ref_max_depth=32,
    peers=("vtk",),
)

FULL = Preset(
    name="full",
    max_scenes=None,
    methods=MODES + RIVALS,
    backends=ALL_BACKENDS,
    sweep=FULL_SWEEP,
    repeat=5,
    max_repeat_s=4.0,  # a Torch render of seconds gets one to three repeats, Warp's five
    ref_spp=4096,
    peers=("vtk", "mitsuba"),
)

#: The default when neither --quick nor --full is given: every mode and the
#: rival on the fastest backend (``warp``, resolved to the device present when
#: the bench runs), each method's cost knob swept, a reference converged to
#: :data:`DEFAULT_REF_ERROR`, no peers, no reference twins and no full-pipeline
#: comparison (they answer the developer's questions, not the user's).
DEFAULT = Preset(name="default", methods=MODES + RIVALS, backends=("warp",),
                 sweep=DEFAULT_SWEEP, repeat=3, max_repeat_s=2.0,
                 ref_spp=DEFAULT_REF_MAX_SPP, ref_error=DEFAULT_REF_ERROR,
                 features_check=False, twins=False, peers=())

PRESETS = {p.name: p for p in (QUICK, FULL, DEFAULT)}
