"""The registries: every fact about a method, a backend and a phase function.

In the style of colour-science's ``*_METHODS`` mappings, each kind of thing has
one mapping here and every list elsewhere is derived from it: the CLI's
choices, the scene validator, the feature planner, ``render-all``, the bench's
presets and the parametrised tests. Adding a method is one :class:`MethodInfo`
entry plus its stage code; its ``entry`` names, per backend family, the stage
entry that family renders it with.

The core never imports a backend: each backend package registers its family
here when it is imported (:func:`register_family`, a callable that loads its
stage code on the first render), and the layer above the backends
(:mod:`measure`, :mod:`lessons`) imports both packages. The import test sees
every one of these arrows: they all point down.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Callable, Optional

from .errors import MethodError

# --- backends ---------------------------------------------------------------


@dataclass(frozen=True)
class BackendInfo:
    """A backend: its family (``cpu``: the NumPy/Torch reference, ``warp``: the
    Warp kernels), the device it runs on and what it needs installed."""

    name: str
    family: str
    device: str          # "cpu", "cuda" or "auto" (CUDA if present, else CPU)
    summary: str
    speed: int = 9       # rank among the backends that run anywhere: 1 is the fastest


# speed ranks from the bench (README, "this 2-core CPU, warp-cpu": the cloud's
# two_stream takes 4.3 s on warp-cpu, 9.7 s on numpy; torch is slower than numpy there)
BACKENDS: dict[str, BackendInfo] = {b.name: b for b in (
    BackendInfo("numpy", "cpu", "cpu", "the CPU reference on NumPy", speed=2),
    BackendInfo("torch", "cpu", "cpu", "the CPU reference on Torch tensors", speed=3),
    BackendInfo("torch-cuda", "cpu", "cuda", "the CPU reference's code on Torch CUDA tensors"),
    BackendInfo("warp", "warp", "auto", "Warp kernels, on CUDA if present, else CPU", speed=1),
    BackendInfo("warp-cpu", "warp", "cpu", "Warp kernels on Warp's CPU device"),
    BackendInfo("warp-cuda", "warp", "cuda", "Warp kernels on a CUDA GPU"),
)}



@dataclass(frozen=True)
class FamilyRunner:
    """What a backend family registers.

    ``render(entry, scene, medium, method, backend, **request)`` renders a
    method whose registry ``entry`` for the family is ``entry``;
    ``cuda_available()`` says whether the family finds a CUDA device (for the
    ``auto`` device of :data:`BACKENDS`).
    """

    family: str
    render: Callable
    cuda_available: Callable[[], bool]
    entries: tuple[str, ...]
    resident: Callable = None          # (medium, backend) -> volgi.resident.ResidentState
    memory_bytes: Callable = lambda backend: None   # the backend's device memory, or None


_FAMILY_RUNNERS: dict[str, FamilyRunner] = {}


def register_family(family: str, render: Callable, entries: tuple[str, ...],
                    cuda_available: Optional[Callable[[], bool]] = None, *,
                    resident: Callable, memory_bytes: Optional[Callable] = None) -> None:
    """Called by a backend package on import: ``render`` renders the ``entries``
    (the names a method's :attr:`MethodInfo.entry` uses) on ``family``;
    ``resident(medium, backend)`` builds a medium's resident state there;
    ``memory_bytes(backend)`` is the device's memory (None: unknown)."""
    if family not in {b.family for b in BACKENDS.values()}:
        raise ValueError(f"family: expected one of the BACKENDS' families, got {family!r}")
    _FAMILY_RUNNERS[family] = FamilyRunner(family, render, cuda_available or (lambda: False),
                                           tuple(entries), resident,
                                           memory_bytes or (lambda backend: None))


#: the entry-point group the backend packages advertise their families in
#: (``pyproject.toml``: ``[project.entry-points."volgi.backends"]``, family = package)
BACKEND_ENTRY_POINTS = "volgi.backends"


def _load_family(family: str) -> None:
    """Import the package that advertises ``family`` as an entry point of
    :data:`BACKEND_ENTRY_POINTS`; importing it registers the family.

    The core names no backend: the installed distribution's metadata does, so
    ``volgi.render.render`` works without importing a backend first. An arrow
    down, declared in ``pyproject.toml`` (``tests/test_api.py`` checks that
    every entry point names a backend room of the import test's floors)."""
    from importlib.metadata import entry_points
    for ep in entry_points(group=BACKEND_ENTRY_POINTS, name=family):
        ep.load()


_PROBED: set[str] = set()


def family_runner(family: str) -> FamilyRunner:
    """The runner ``family`` registered, loading its package through its entry
    point on first need and probing its devices once (quietly); a one-line
    error when no installed package provides it."""
    if family not in _FAMILY_RUNNERS:
        _load_family(family)
    try:
        runner = _FAMILY_RUNNERS[family]
    except KeyError:
        raise MethodError(f"backend: the {family} family is not loaded (no package advertises "
                          f"it as a {BACKEND_ENTRY_POINTS!r} entry point; reinstall volgi with "
                          f"`pip install -e .`, or import its package first)") from None
    if family not in _PROBED:      # once: Warp's native no-CUDA-driver line dropped
        _PROBED.add(family)
        from .native_output import dropping_native_lines
        with dropping_native_lines():
            runner.cuda_available()
    return runner


def forget_light_state() -> None:
    """Forget the light transport every live resident state keeps
    (:meth:`volgi.resident.ResidentState.forget_light`): the next frame of
    each solves its light anew. A caller holding a
    :class:`volgi.render.Renderer` calls its ``forget_light`` instead."""
    from .resident import LIVE
    for state in list(LIVE):
        state.forget_light()


def backends_of(family: str) -> tuple[str, ...]:
    return tuple(n for n, b in BACKENDS.items() if b.family == family)


CPU_BACKENDS = backends_of("cpu")
WARP_BACKENDS = backends_of("warp")

# --- light models ------------------------------------------------------------


@dataclass(frozen=True)
class ParamInfo:
    """One coefficient of a light model: its range and what it means physically."""

    name: str
    lo: float
    hi: float
    meaning: str
    integer: bool = False     # a build-time constant (a Warp kernel is specialised on it)


#: The interface every light model supplies, under these names, on both
#: backends: ``cpu_reference`` a light-state class, ``gpu_warp`` a kernel set
#: (``docs/ADDING_A_METHOD.md``; ``tests/test_mirror.py`` checks both sides).
LIGHT_MODEL_STAGES = ("initial_light", "next_slice", "direct", "in_scattered", "slots",
                      "modelled")


@dataclass(frozen=True)
class LightModelInfo:
    """What the light buffer of a slicer method carries, and how it is fitted.

    Attributes
    ----------
    name : str
        The model's name in ``RenderResult.info["modelled"]["light_model"]``.
    module : str, optional
        The file both twins live in, without ``.py`` (``cpu_reference/<module>.py``
        and ``gpu_warp/<module>.py``): each backend loads its own on first use,
        and the classes there register themselves (:func:`register_light_model`).
        None for classes registered by whoever imports them (a test's toy).
    params : tuple of ParamInfo
        The coefficient table (defaults in ``volgi/data/model_params.toml``).
    prior : dict
        Where a calibration starts (``volgi calibrate``): the coefficients
        before any fit, so that a fit does not depend on the shipped defaults.
    """

    name: str
    module: Optional[str] = None
    params: tuple[ParamInfo, ...] = ()
    prior: dict = field(default_factory=dict)


#: (family, light model) -> the family's light state: the reference's class
#: (:class:`cpu_reference.light_buffer.LightState` and its kin) or the Warp kernel
#: set (:class:`gpu_warp.light_buffer.LightState` ...), with the stages of
#: :data:`LIGHT_MODEL_STAGES`; each class registers itself
#: (:func:`register_light_model`) when its backend module loads
_LIGHT_CLASSES: dict[tuple[str, str], type] = {}


def register_light_model(family: str, name: str) -> Callable[[type], type]:
    """Class decorator: the light state of light model ``name`` on ``family``
    (``"cpu"`` or ``"warp"``)."""
    def register(cls: type) -> type:
        _LIGHT_CLASSES[(family, name)] = cls
        return cls
    return register


def light_class(family: str, info: "LightModelInfo") -> type:
    """The class ``family`` registered for the light model ``info``."""
    try:
        return _LIGHT_CLASSES[(family, info.name)]
    except KeyError:
        raise MethodError(f"light model: {info.name} has no {family} light state registered "
                          f"(expected a class decorated with register_light_model)") from None


KNISS = LightModelInfo("kniss", "light_buffer")

OCTAVES = LightModelInfo(
    "octaves", "light_models",
    params=(
        ParamInfo("a", 0.0, 1.0, "extinction of octave k relative to the last (sigma_t a^k)"),
        ParamInfo("b", 0.0, 1.0, "weight of octave k relative to the last (b^k)"),
        ParamInfo("c", 0.0, 1.0, "anisotropy of octave k relative to the last (g c^k)"),
        ParamInfo("q", 0.0, 4.0, "albedo power per order: octave k scatters albedo^(q k)"),
        ParamInfo("octaves", 1, 16, "how many octaves are summed", integer=True),
    ),
    # Wrenninge et al. 2013's a = b = c = 1/2, one albedo factor per scattering
    # order, six octaves
    prior={"a": 0.5, "b": 0.5, "c": 0.5, "q": 1.0, "octaves": 6})

SCATTERED = LightModelInfo(
    "scattered", "light_models",
    params=(
        ParamInfo("gain", 0.0, 10.0, "share of the light scattered out of the direct beam "
                  "that the indirect buffer carries on (and the eye sees of it)"),
        ParamInfo("c_s", 0.0, 10.0, "indirect loss to scattering, in units of the reduced "
                  "scattering coefficient sigma_s (1 - g)"),
        ParamInfo("c_r", 0.0, 10.0, "blur radius in units of the diffusion length "
                  "sqrt(2 ds / (3 sigma_s (1 - g))) per slice"),
    ),
    prior={"gain": 1.0, "c_s": 1.0, "c_r": 1.0})     # unit coefficients

TWO_STREAM = LightModelInfo(
    "two_stream", "two_stream",
    params=(
        ParamInfo("gain", 0.0, 10.0, "share of the diffuse fluxes' in-scattering the eye "
                  "sees ((F+ + F-) / (2 pi) at 1)"),
        ParamInfo("c_d", 0.1, 10.0, "diffusivity: the diffuse fluxes' path length per unit "
                  "depth (2 for a hemisphere of isotropic radiance)"),
        ParamInfo("c_b", 0.0, 1.0, "share of the direct light's scattering sent back, in units "
                  "of (1 - g) / 2"),
        ParamInfo("c_a", 0.0, 1.0, "anisotropy the diffuse fluxes keep: the eye sees each "
                  "through the phase function with g c_a"),
    ),
    # the physical values: in-scattering (F+ + F-) / (2 pi), a hemisphere's
    # diffusivity 2, the back-scattered share (1 - g) / 2
    prior={"gain": 1.0, "c_d": 2.0, "c_b": 0.999, "c_a": 0.5})

# --- methods ----------------------------------------------------------------


@dataclass(frozen=True)
class MethodInfo:
    """Every fact about a rendering method.

    Attributes
    ----------
    name, summary : str
    kind : str
        ``local`` (no light transport), ``slicer`` (a real-time approximation),
        ``denoised`` (a low-spp path tracer with a denoiser: the rival) or
        ``ground_truth`` (what the approximations are measured against).
    lit : bool
        Light from the sun is scattered towards the eye.
    light_pass : bool
        Light is attenuated through the volume before it scatters (shadows).
    indirect : bool
        Multiply scattered light is carried.
    reference : str
        The ground truth the bench measures it against first (every method is
        also measured against ``pathtrace``).
    entry : dict
        Backend family -> the name of the family's stage entry that renders it
        (the family lists its entries when it registers, :func:`register_family`).
    sweep : tuple of str
        The scene ``[render]`` keys that change its image (the bench sweeps
        these and drops the others from a run's settings).
    light : LightModelInfo, optional
        What its light pass carries (slicer methods with a light pass).
    stochastic : bool
        A slicer whose image holds a Monte Carlo estimate (``photon_grid``):
        deterministic for a seed, but its backends agree in distribution, not
        to float rounding, so the slicers' exact cross-backend properties
        leave it to its own tests.
    light_state : bool
        It keeps its light transport between frames of one light and medium
        (a camera move reuses it; kept in the resident state, :mod:`volgi.resident`). A timing of
        it says which frame it is: a new light, or a reuse.
    twins : tuple of str
        Families whose entry is a reference twin, kept to check the fast entry
        stage by stage (tests/test_mirror.py) rather than to race it; a quick
        bench leaves them out.
    """

    name: str
    summary: str
    kind: str
    lit: bool
    light_pass: bool
    indirect: bool
    reference: str
    entry: dict = field(default_factory=dict)
    sweep: tuple[str, ...] = ()
    light: Optional[LightModelInfo] = None
    stochastic: bool = False
    light_state: bool = False
    twins: tuple[str, ...] = ()

    @property
    def backends(self) -> tuple[str, ...]:
        return tuple(n for n, b in BACKENDS.items() if b.family in self.entry)

    @property
    def is_slicer(self) -> bool:
        return self.kind in ("local", "slicer")

    @property
    def is_ground_truth(self) -> bool:
        return self.kind == "ground_truth"

    @property
    def full_transport(self) -> bool:
        """Light from every source takes every path (the path tracers)."""
        return self.kind in ("ground_truth", "denoised")


#: the entries of the half-angle slicer (a new light-buffer method renders with them)
HALF_ANGLE = MappingProxyType({"cpu": "half_angle", "warp": "half_angle"})
_HALF_ANGLE = HALF_ANGLE
_SHADOW_VOLUME = {"cpu": "shadow_volume", "warp": "shadow_volume"}
_SLICER_KEYS = ("slices", "surface_shading")
_BLUR_KEYS = ("taps", "cone_angle", "jitter", "blur")

METHODS: dict[str, MethodInfo] = {m.name: m for m in (
    MethodInfo("emission_absorption", "local emission and absorption, no light transport",
               "local", lit=False, light_pass=False, indirect=False,
               reference="raymarch_single", entry=_HALF_ANGLE, sweep=("slices",)),
    MethodInfo("single", "single scattering, unattenuated light (no shadows)",
               "slicer", lit=True, light_pass=False, indirect=False,
               reference="raymarch_single", entry=_HALF_ANGLE, sweep=_SLICER_KEYS),
    MethodInfo("shadowed", "single scattering with volumetric shadows (half-angle slicing)",
               "slicer", lit=True, light_pass=True, indirect=False,
               reference="raymarch_single", entry=_HALF_ANGLE,
               sweep=_SLICER_KEYS + ("light_buffer",), light=KNISS),
    MethodInfo("multiple", "shadows + approximate multiple scattering (Kniss 2003)",
               "slicer", lit=True, light_pass=True, indirect=True,
               reference="pathtrace", entry=_HALF_ANGLE,
               sweep=_SLICER_KEYS + ("light_buffer",) + _BLUR_KEYS, light=KNISS),
    MethodInfo("octaves", "shadows + multiple scattering as octaves of single scattering "
               "(Wrenninge et al. 2013)", "slicer", lit=True, light_pass=True, indirect=False,
               reference="pathtrace", entry=_HALF_ANGLE,
               sweep=_SLICER_KEYS + ("light_buffer",), light=OCTAVES),
    MethodInfo("multiple_ec", "shadows + energy-consistent multiple scattering (an indirect "
               "buffer of scattered light, similarity-relation blur)", "slicer", lit=True,
               light_pass=True, indirect=True, reference="pathtrace", entry=_HALF_ANGLE,
               sweep=_SLICER_KEYS + ("light_buffer", "taps", "jitter"), light=SCATTERED),
    MethodInfo("two_stream", "shadows + multiple scattering as two diffuse fluxes along each "
               "light ray, one with the light and one against it (solved per ray)", "slicer",
               lit=True, light_pass=True, indirect=True, reference="pathtrace",
               entry=_HALF_ANGLE, sweep=_SLICER_KEYS + ("light_buffer",), light=TWO_STREAM),
    MethodInfo("diffusion", "shadows + multiple scattering by flux-limited diffusion on a "
               "grid over the volume (Koerner et al. 2014), added to the exact single "
               "scattering", "slicer", lit=True, light_pass=True, indirect=True,
               reference="pathtrace", entry={"cpu": "diffusion", "warp": "diffusion"},
               sweep=_SLICER_KEYS + ("light_buffer", "diffusion_grid", "flux_limiter"),
               light=KNISS, light_state=True, twins=("cpu",)),
    # shadowed's slicer (Kniss's light buffer) plus its own photon pass and eye
    # march, as shadow_volume is a slicer of its own with Kniss's light
    MethodInfo("photon_grid", "shadows + multiple scattering from photons traced in 3-D and "
               "gathered on a coarse grid (Elek et al. 2012)", "slicer", lit=True,
               light_pass=True, indirect=True, reference="pathtrace",
               entry={"cpu": "photon_grid", "warp": "photon_grid"},
               sweep=_SLICER_KEYS + ("light_buffer",), light=KNISS, stochastic=True,
               light_state=True, twins=("cpu",)),
    MethodInfo("shadow_volume", "shadows from a light-attenuation volume swept first",
               "slicer", lit=True, light_pass=True, indirect=False,
               reference="raymarch_single", entry=_SHADOW_VOLUME,
               sweep=_SLICER_KEYS + ("light_buffer",), light=KNISS),
    MethodInfo("raymarch_single", "ground truth: exact single scattering by ray marching",
               "ground_truth", lit=True, light_pass=True, indirect=False,
               reference="pathtrace",
               entry={"warp": "raymarch_single"}, sweep=("step",)),
    MethodInfo("pathtrace", "ground truth: Monte Carlo path tracing of the full RTE",
               "ground_truth", lit=True, light_pass=True, indirect=True,
               reference="pathtrace",
               entry={"warp": "pathtrace"}, sweep=("spp",)),
    MethodInfo("pathtrace_oidn", "the rival: path tracing at a few spp + Intel Open Image Denoise",
               "denoised", lit=True, light_pass=True, indirect=True,
               reference="pathtrace",
               entry={"warp": "pathtrace_oidn"}, sweep=("spp",)),
)}


def method_names(kind: str | None = None) -> tuple[str, ...]:
    """Method names in registry order, optionally of one ``kind`` (``slicer``
    includes ``local``: every method that slices)."""
    if kind is None:
        return tuple(METHODS)
    if kind == "slicer":
        return tuple(n for n, m in METHODS.items() if m.is_slicer)
    return tuple(n for n, m in METHODS.items() if m.kind == kind)


def default_backend(method: str) -> str:
    """The fastest backend that runs ``method`` on any machine (``warp`` where
    the method has Warp kernels: CUDA if present, else Warp's CPU device)."""
    runs = [BACKENDS[b] for b in METHODS[method].backends if BACKENDS[b].device != "cuda"]
    return min(runs, key=lambda b: b.speed).name


def light_buffer_methods(light: Optional[LightModelInfo] = None) -> tuple[str, ...]:
    """The methods half-angle slicing renders with a light model on its light
    buffer (of ``light`` only, if given), in registry order."""
    return tuple(n for n, m in METHODS.items() if m.light is not None and m.entry == HALF_ANGLE
                 and (light is None or m.light == light))


SLICER_METHODS = method_names("slicer")
GROUND_TRUTH_METHODS = method_names("ground_truth")

# --- phase functions --------------------------------------------------------


@dataclass(frozen=True)
class PhaseInfo:
    """A phase function: its parameters and whether it is a mixture of two."""

    name: str
    summary: str
    params: tuple[str, ...] = ()
    mixture: bool = False


PHASES: dict[str, PhaseInfo] = {p.name: p for p in (
    PhaseInfo("isotropic", "1 / (4 pi): every direction alike"),
    PhaseInfo("hg", "Henyey-Greenstein, mean cosine g", ("g",)),
    PhaseInfo("schlick", "Schlick's rational approximation of HG", ("g",)),
    PhaseInfo("cornette_shanks", "Cornette-Shanks: HG with a Rayleigh-like factor", ("g",)),
    PhaseInfo("mie_hazy", "Nishita's hazy Mie approximation, (0.5 + 4.5 ((1 + mu) / 2)^8) / (4 pi)"),
    PhaseInfo("mie_murky", "Nishita's murky Mie approximation, (0.5 + 16.5 ((1 + mu) / 2)^32) / (4 pi)"),
    PhaseInfo("mix", "weight * a + (1 - weight) * b of two lobes", ("weight", "a", "b"),
              mixture=True),
)}

PHASE_TYPES = tuple(PHASES)
#: Lobes a mixture may hold (everything but a mixture).
LOBE_TYPES = tuple(n for n, p in PHASES.items() if not p.mixture)
