"""The scene format as one table: every section and key, its type, default,
range, limit and physical meaning.

The validator (:mod:`volgi.scene_io`) reads this table to know which keys exist
and to check each value's type, range and limit; the reference page
``docs/SCENE_FORMAT.md`` is generated from it, so the page and the code cannot
disagree. Defaults are not restated here: they are read from the dataclasses
of :mod:`volgi.scene`, the one place they are set. Rules that tie keys together
(``fov`` only for a perspective camera, ``transport_colour`` required by
``indirect = "transport"``) are enforced by the section parsers and stated in
each key's ``note``.

Regenerate the page after editing the table::

    python -m volgi.scene_schema            # writes docs/SCENE_FORMAT.md
    python -m volgi.scene_schema --check    # exit 1 if the page is stale
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Optional

from . import scene as _scene
from . import limits as _limits
from .limits import (FLOAT32_MAX, INT32_MAX, MAX_LIGHT_BUFFER, MAX_RADIANCE,
                     MAX_SAMPLES_PER_RAY, MAX_TAPS, MAX_DIFFUSION_GRID)
from .diffusion_grid import FLUX_LIMITERS
from .registry import LOBE_TYPES, METHODS, PHASES
from .transfer_functions import TRANSFER_PRESETS
from .volumes import BUILTIN_VOLUMES, VOLUME_SUFFIXES

#: ``Key.default`` for a key whose default is the dataclass field of its name
FROM_DATACLASS = "<dataclass>"
#: ``Key.default`` for a key that must be given
REQUIRED = "<required>"

#: value kinds; the first seven are checked by the validator's ``check`` alone
SIMPLE_KINDS = ("string", "choice", "integer", "number", "rgb", "vec3", "direction")
KINDS = SIMPLE_KINDS + ("source", "resolution", "points", "labels", "phase")

_TYPE_WORDS = {
    "string": "string", "choice": "string (one of)", "integer": "integer",
    "number": "number", "rgb": "RGB: 3 numbers or one", "vec3": "3 numbers [x, y, z]",
    "direction": "3 numbers [x, y, z], not all 0", "source": "string: name or file",
    "resolution": "integer or [x, y, z] integers", "points": "list of control points",
    "labels": "table of label tables", "phase": "string or phase table",
}


@dataclass(frozen=True)
class Key:
    """One scene key.

    ``key`` is dotted (``render.slices``; ``transfer.labels.<label>.density``
    for a key of every label table). ``lo``/``hi`` (open or closed) are the
    physical range; ``limit`` is the largest value the implementation accepts
    (for numbers that may be negative, the largest magnitude) and ``why`` says
    what sets it. ``width`` is the number of values after ``s`` in a control
    point. ``unit`` is said once, here.
    """

    key: str
    kind: str
    meaning: str
    unit: str = ""
    lo: Optional[float] = None
    hi: Optional[float] = None
    lo_open: bool = False
    hi_open: bool = False
    limit: Optional[float] = None
    why: str = ""
    choices: tuple[str, ...] = ()
    default: Any = FROM_DATACLASS
    note: str = ""
    width: int = 0

    @property
    def section(self) -> str:
        return self.key.rpartition(".")[0]

    @property
    def name(self) -> str:
        return self.key.rpartition(".")[2]


_F32 = "float32"
_RAD = "keeps radiance x phase inside float32"
#: phase types that take an asymmetry ``g``
PHASE_G_TYPES = tuple(n for n, p in PHASES.items() if "g" in p.params)

#: sections in file order, each with what it describes
SECTIONS = MappingProxyType({
    "": "Top-level keys, before the first section.",
    "volume": "Where the scalar field comes from and the box it fills (centred at the origin, "
              "longest side spanning [-1, 1] unless `size` is given). Required.",
    "transfer": "Maps from the volume's scalar `s` to density, albedo and emission: "
                "piecewise-linear control points, or a table per integer label.",
    "transfer.labels.<label>": "One entry of `[transfer.labels]`, keyed by an integer label "
                               ">= 0 (quoted in TOML: `\"3\" = { density = 0.5 }`).",
    "medium": "Optical properties: extinction `sigma_t = density_scale * density` per world "
              "unit, single-scattering albedo, phase function, emission.",
    "medium.phase": "A phase function, normalised to integrate to 1 over the sphere (unit "
                    "1/sr). Written as a type name (`phase = \"isotropic\"`) or a table; "
                    "`a` and `b` of a `mix` are phase tables of their own.",
    "light": "A directional light and optional constant ambient light.",
    "camera": "A pinhole perspective or an orthographic camera. Images are `(height, width)`, "
              "row 0 at the top, where `up` points.",
    "render": "The method and its knobs; `volgi render` flags override some of them.",
})

#: the dataclass each section's defaults are read from
SECTION_TYPES = MappingProxyType({
    "": _scene.Scene, "volume": _scene.VolumeSpec, "transfer": _scene.TransferSpec,
    "medium": _scene.MediumSpec, "medium.phase": _scene.PhaseSpec, "light": _scene.LightSpec,
    "camera": _scene.CameraSpec, "render": _scene.RenderSpec,
})

_KEYS = (
    # ---- top level
    Key("name", "string", "Scene name, shown in reports.", default="the file's stem"),
    Key("description", "string", "Free text: which figure of the seed the scene reproduces."),
    # ---- [volume]
    Key("volume.source", "source", "A built-in volume or a file path, relative to the scene "
        "file's folder. Files hold raw values `(z, y, x)` (`.npy`), VTK image data (read "
        "with their spacing), an OpenVDB grid (`.vdb`, read by OpenVDB's Python bindings, "
        "Debian's `python3-openvdb`) or a NanoVDB grid (`.nvdb`, read by Warp's `wp.Volume`); "
        "a sparse grid is read densely over its active voxels' bounding box, with its voxel "
        "size as spacing. Raw values are densities unless `[transfer]` maps them: they must "
        "be >= 0 without a density map or preset, and may be negative (Hounsfield units, "
        "a level set's signed distance) with one.", default=REQUIRED),
    Key("volume.resolution", "resolution", "Voxel counts `[x, y, z]` of a procedural source "
        "(one integer: a cube).", "voxels", lo=1, limit=INT32_MAX,
        why="all voxels together index as int32 and must fit in memory",
        note="procedural sources only; a file or frog keeps its own"),
    Key("volume.size", "vec3", "World extent `[x, y, z]` of the box.", "world units",
        lo=0.0, lo_open=True, limit=FLOAT32_MAX, why=_F32,
        note="default: longest side 2, the others by voxel count x spacing"),
    Key("volume.array", "string", "Name of the array to read from a VTK file, or of the "
        "grid to read from a `.vdb` or `.nvdb` file.",
        note="VTK and VDB files only; default: the active or only array, or the grid "
        "`density`, else the only scalar grid"),
    Key("volume.seed", "integer", "Seed of a procedural source's noise.", lo=0),
    Key("volume.downsample", "integer", "Keep every n-th voxel per axis (labels) or average "
        "n^3 blocks (densities); 1 keeps all.", lo=1, note="file and frog volumes only"),
    # ---- [transfer]
    Key("transfer.density", "points", "Density `d` at scalar `s`: `[[s, d], ...]` sorted by "
        "`s`, linear between, clamped at the ends (identity when absent).", lo=0.0,
        limit=FLOAT32_MAX, why=_F32, width=1, note="excludes `labels`"),
    Key("transfer.albedo", "points", "Albedo at scalar `s`: `[[s, r, g, b], ...]` "
        "(`medium.albedo` when absent).", lo=0.0, hi=1.0, width=3, note="excludes `labels`"),
    Key("transfer.emission", "points", "Emitted radiance at scalar `s`: `[[s, r, g, b], ...]` "
        "(`medium.emission` when absent).", "radiance per unit opacity", lo=0.0,
        limit=MAX_RADIANCE, why=_RAD, width=3, note="excludes `labels`"),
    Key("transfer.preset", "choice", "Named density and albedo maps: " + "; ".join(
        f"`{n}` {p.summary}" for n, p in TRANSFER_PRESETS.items()) + ". The control points "
        "are listed under *Transfer presets* below. A `density` or `albedo` given beside it "
        "replaces that map; the preset's `density_scale` applies unless `[medium]` gives one.",
        choices=tuple(TRANSFER_PRESETS), note="excludes `labels`"),
    Key("transfer.labels", "labels", "Per-label density, albedo and emission for a label "
        "volume (see `[transfer.labels.<label>]`); voxels are looked up by nearest label. "
        "Labels not in the table are empty.", note="excludes density/albedo/emission maps"),
    Key("transfer.labels.<label>.density", "number", "Density of the label (multiplies "
        "`medium.density_scale`).", lo=0.0, limit=FLOAT32_MAX, why=_F32,
        default=_scene.LABEL_DENSITY),
    Key("transfer.labels.<label>.albedo", "rgb", "Albedo of the label.", lo=0.0, hi=1.0,
        default="medium.albedo"),
    Key("transfer.labels.<label>.emission", "rgb", "Emitted radiance of the label.",
        "radiance per unit opacity", lo=0.0, limit=MAX_RADIANCE, why=_RAD,
        default="medium.emission, else 0"),
    # ---- [medium]
    Key("medium.density_scale", "number", "Extinction `sigma_t` at density 1.",
        "1/world unit", lo=0.0, limit=FLOAT32_MAX, why=_F32),
    Key("medium.albedo", "rgb", "Single-scattering albedo: `sigma_s = albedo * sigma_t`, "
        "`sigma_a = (1 - albedo) * sigma_t`.", lo=0.0, hi=1.0),
    Key("medium.extinction", "rgb", "Per-channel scale of `sigma_t` (1, 1, 1: achromatic).",
        lo=0.0, lo_open=True, limit=FLOAT32_MAX, why=_F32),
    Key("medium.phase", "phase", "The phase function (see `[medium.phase]`)."),
    Key("medium.indirect", "choice", "How `multiple` attenuates its indirect light: by "
        "absorption `(1 - albedo) sigma_t`, or by `sigma_t (1 - transport_colour)`.",
        choices=_scene.INDIRECT_MODELS),
    Key("medium.transport_colour", "rgb", "Colour the indirect light keeps per unit "
        "extinction.", lo=0.0, hi=1.0, note="required when `indirect = \"transport\"`"),
    Key("medium.emission", "rgb", "Emitted radiance: a sample of opacity alpha adds "
        "`alpha * emission`, so a thick region glows with exactly this radiance.",
        "radiance", lo=0.0, limit=MAX_RADIANCE, why=_RAD),
    # ---- [medium.phase]
    Key("medium.phase.type", "choice", "Phase function: " + "; ".join(
        f"`{n}` {p.summary}" for n, p in PHASES.items()) + ".", choices=tuple(PHASES),
        default=REQUIRED),
    Key("medium.phase.g", "number", "Asymmetry: the mean cosine for `hg`; g > 0 scatters "
        "forward.", lo=-1.0, hi=1.0, lo_open=True, hi_open=True,
        note="only " + ", ".join(PHASE_G_TYPES)),
    Key("medium.phase.weight", "number", "Weight `w` of `w * a + (1 - w) * b`.", lo=0.0,
        hi=1.0, note="only `mix`"),
    Key("medium.phase.a", "phase", "First lobe of a `mix`.", default=REQUIRED,
        note="only `mix`; lobes: " + ", ".join(LOBE_TYPES) + " (or a nested `mix`)"),
    Key("medium.phase.b", "phase", "Second lobe of a `mix`.", default=REQUIRED,
        note="only `mix`"),
    # ---- [light]
    Key("light.type", "choice", "Kind of light.", choices=("directional",)),
    Key("light.direction", "direction", "Direction the light travels (normalised on load).",
        note="any scale; refused when all 0"),
    Key("light.irradiance", "rgb", "Irradiance `E` on a plane perpendicular to the light.",
        "radiance x sr", lo=0.0, limit=MAX_RADIANCE, why=_RAD),
    Key("light.ambient", "rgb", "Constant radiance arriving from every direction.",
        "radiance", lo=0.0, limit=MAX_RADIANCE, why=_RAD),
    # ---- [camera]
    Key("camera.type", "choice", "Projection.", choices=("perspective", "orthographic")),
    Key("camera.position", "vec3", "Eye position.", "world units", limit=FLOAT32_MAX, why=_F32),
    Key("camera.target", "vec3", "Point the camera looks at.", "world units",
        limit=FLOAT32_MAX, why=_F32, note="different from `position`"),
    Key("camera.up", "direction", "Up vector: points to image row 0.",
        note="not parallel to `target - position`"),
    Key("camera.fov", "number", "Vertical field of view.", "degrees", lo=0.0, hi=180.0,
        lo_open=True, hi_open=True, note="perspective only"),
    Key("camera.extent", "number", "World-space height of the view.", "world units", lo=0.0,
        lo_open=True, limit=FLOAT32_MAX, why=_F32, note="orthographic only"),
    Key("camera.width", "integer", "Image width.", "pixels", lo=1, limit=INT32_MAX,
        why="int32; width x height must fit in memory"),
    Key("camera.height", "integer", "Image height.", "pixels", lo=1, limit=INT32_MAX,
        why="int32; width x height must fit in memory"),
    # ---- [render]
    Key("render.method", "choice", "Rendering method: " + "; ".join(
        f"`{n}` {m.summary}" for n, m in METHODS.items()) + ".", choices=tuple(METHODS)),
    Key("render.slices", "integer", "Slice count of the slicers (steps of the shadow volume).",
        lo=1, limit=MAX_SAMPLES_PER_RAY, why="samples along a ray"),
    Key("render.light_buffer", "integer", "Light-buffer side; at least 4: the buffer keeps a "
        "texel of margin on each side for bilinear lookups at the rim, and a shadow needs "
        "texels inside the box's outline.", "texels", lo=4,
        limit=MAX_LIGHT_BUFFER, why="side^2 texels index as int32"),
    Key("render.taps", "integer", "Blur taps of the indirect light (`multiple`).", lo=1,
        limit=MAX_TAPS, why="a K-tap disk average errs ~1/K"),
    Key("render.cone_angle", "number", "Half angle of the cone the indirect light spreads in; "
        "blur radius `ds * tan(cone_angle)`.", "degrees", lo=0.0, hi=90.0, hi_open=True),
    Key("render.jitter", "choice", "Tap pattern of the blur: fixed, blue noise per texel, or "
        "rotated per slice.", choices=_scene.JITTER_PATTERNS),
    Key("render.blur", "choice", "Blur the indirect light while it propagates, or when the eye "
        "pass looks it up.", choices=_scene.BLUR_PLACEMENTS),
    Key("render.surface_shading", "number", "Blend of gradient Blinn-Phong shading into the "
        "volume light (0: none).", lo=0.0, hi=1.0),
    Key("render.background", "rgb", "Radiance behind the volume.", "radiance", lo=0.0,
        limit=MAX_RADIANCE, why=_RAD),
    Key("render.sampler", "choice", "Warp volume sampling: exact float trilinear (`array`) or "
        "hardware-style texture filtering.", choices=_scene.SAMPLERS),
    Key("render.precision", "choice", "Precision of the Warp light buffer.",
        choices=_scene.PRECISIONS),
    Key("render.spp", "integer", "Samples per pixel of `pathtrace`.", lo=1, limit=INT32_MAX,
        why="int32"),
    Key("render.max_depth", "integer", "Most scattering events per path of `pathtrace` "
        "(1: single scattering).", lo=1, limit=INT32_MAX,
        why="the path tracer counts depth in int32"),
    Key("render.seed", "integer", "Random seed of the ground truths.", lo=0, limit=INT32_MAX,
        why="the kernels take an int32 seed"),
    Key("render.step", "number", "Initial ray-march step of `raymarch_single` (0: the "
        "smallest voxel side); refined by halving until converged.", "world units",
        lo=0.0, limit=FLOAT32_MAX, why=_F32,
        note=f"box diagonal / step <= {MAX_SAMPLES_PER_RAY} samples"),
    Key("render.diffusion_grid", "integer", "Cells of `diffusion`'s grid along the box's "
        "longest side (the others in proportion), at most the medium's own voxels there.",
        "cells", lo=1, limit=MAX_DIFFUSION_GRID,
        why="n^3 cells, a sparse row of 7 entries each, must fit in memory"),
    Key("render.flux_limiter", "choice", "Flux limiter of `diffusion`: Levermore-Pomraning, "
        "Wilson, or none (classic diffusion).", choices=FLUX_LIMITERS),
)

#: every key by its dotted name
KEYS = MappingProxyType({k.key: k for k in _KEYS})


def keys_in(section: str) -> tuple[str, ...]:
    """Key names of a section (``""``: top-level keys and the section names)."""
    names = tuple(k.name for k in _KEYS if k.section == section)
    if section == "":
        names += tuple(s for s in SECTIONS if s and "." not in s)
    return names


def default_of(key: str) -> Any:
    """The default of ``key``: its dataclass field's, or the table's own entry."""
    k = KEYS[key]
    if k.default != FROM_DATACLASS:
        return k.default
    f = {f.name: f for f in dataclasses.fields(SECTION_TYPES[k.section])}[k.name]
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return f.default


# ---------------------------------------------------------------------------
# the reference page


def _toml(value: Any) -> str:
    """A default as a reader would write it in TOML."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, _scene.PhaseSpec):
        return f'"{value.type}"'
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _number(x: float) -> str:
    if float(x).is_integer() and abs(x) < 1e16:
        return str(int(x))
    return f"{x:.8g}"


def range_words(lo, hi, lo_open=False, hi_open=False, limit=None) -> str:
    """`` >= 0``, `` in (-1, 1)``, `` >= 1 and <= 65536``: a range as the
    validator's messages and the reference page both say it."""
    if hi is None and limit is not None:
        if lo is None:
            return f" in [-{_number(limit)}, {_number(limit)}]"
        return f" {'>' if lo_open else '>='} {_number(lo)} and <= {_number(limit)}"
    if lo is None and hi is None:
        return ""
    if hi is None:
        return f" > {_number(lo)}" if lo_open else f" >= {_number(lo)}"
    if lo is None:
        return f" < {_number(hi)}" if hi_open else f" <= {_number(hi)}"
    return f" in {'(' if lo_open else '['}{_number(lo)}, {_number(hi)}{')' if hi_open else ']'}"


def _allowed(k: Key) -> str:
    if k.kind == "choice":
        return ", ".join(f"`{c}`" for c in k.choices)
    if k.kind == "source":
        return (", ".join(f"`{c}`" for c in BUILTIN_VOLUMES) + "; or a file ending in "
                + ", ".join(f"`{c}`" for c in VOLUME_SUFFIXES))
    words = range_words(k.lo, k.hi, k.lo_open, k.hi_open).strip()
    return words or "any"


def _default(k: Key) -> str:
    """The default cell: TOML for a value, italic words for one set elsewhere."""
    if k.default == REQUIRED:
        return "*required*"
    if isinstance(k.default, str) and k.default != FROM_DATACLASS:
        return f"*{k.default}*"
    return f"`{_toml(default_of(k.key))}`"


def _limit(k: Key) -> str:
    if k.limit is None:
        return ""
    bound = f"magnitude <= {_number(k.limit)}" if k.lo is None else f"<= {_number(k.limit)}"
    return f"{bound} ({k.why})" if k.why else bound


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def format_reference() -> str:
    """The Markdown reference page, generated from the table."""
    out = ["<!-- Generated by `python -m volgi.scene_schema` from volgi/scene_schema.py; "
           "do not edit. -->", "", "# Scene file format", "",
           "A scene is a TOML file; `volgi render FILE.toml` renders it, and the built-in "
           "scenes in `volgi/scene_files/` are examples. Every key below is checked when the "
           "file is loaded, before anything is allocated; a problem is refused in one line "
           "naming the file, the key and what was expected, e.g.", "",
           "    scenes/x.toml: medium.albedo: expected 3 numbers in [0, 1], got [1.2, 0, 0]",
           "", "Unknown sections and keys are refused with a did-you-mean suggestion. "
           "Conventions (axes, units, phase normalisation) are those of "
           "[ALGORITHM.md](ALGORITHM.md) section 2: world space is right-handed with y up, "
           "vectors are `[x, y, z]`, colours are linear RGB (one number means grey). "
           "*Allowed* is the physical range; *limit* is what the implementation can hold, "
           "and why. A scene whose arrays (volume, eye buffer, light buffer, per-slice tables) "
           "cannot fit in this machine's memory is refused with the estimate and the key.", ""]
    for section, about in SECTIONS.items():
        names = [k for k in _KEYS if k.section == section]
        out += [f"## {'[' + section + ']' if section else 'Top level'}", "", about, "",
                "| key | type | default | allowed | limit | unit | meaning |",
                "|---|---|---|---|---|---|---|"]
        for k in names:
            meaning = k.meaning + (f" *({k.note})*" if k.note else "")
            out.append("| " + " | ".join(_cell(c) for c in (
                f"`{k.name}`", _TYPE_WORDS[k.kind], _default(k), _allowed(k),
                _limit(k), k.unit, meaning)) + " |")
        out.append("")
    return "\n".join(out + _presets() + _whole_scene())


def _presets() -> list[str]:
    """The control points of every ``transfer.preset``."""
    out = ["## Transfer presets", "",
           "`[transfer] preset = \"NAME\"` stands for these maps (scalar `s` in the file's "
           "own units), clamped at the end points like any map:", ""]
    for p in TRANSFER_PRESETS.values():
        dens = ", ".join(f"[{_number(a)}, {_number(b)}]" for a, b in p.density)
        alb = ", ".join("[" + ", ".join(_number(v) for v in pt) + "]" for pt in p.albedo)
        out += [f"### `{p.name}`", "", p.summary[0].upper() + p.summary[1:] + ".",
                *([""] + [p.notes] if p.notes else []), "",
                "```toml", "[transfer]", f"density = [{dens}]", f"albedo = [{alb}]", "",
                "[medium]", f"density_scale = {_number(p.density_scale)}", "```", ""]
    return out


def _whole_scene() -> list[str]:
    """The checks of the scene as a whole (:mod:`volgi.limits`), in words."""
    L = _limits
    return [
        "## The scene as a whole", "",
        "Once every key is valid, the loader checks what the keys ask for together:", "",
        f"- **Samples per ray.** At most {L.MAX_SAMPLES_PER_RAY} samples along a ray through "
        "the box: `render.slices` for the slicers, and the box diagonal divided by "
        "`render.step` for `raymarch_single` (before its refinement). The diagonal is exact "
        "for `volume.size` and for procedural sources; for a file, whose voxel counts are "
        "read later, it is the largest a box of longest side 2 can have, 2 sqrt(3).",
        "- **Memory.** Before anything is allocated the render's arrays are estimated from "
        f"below: {L.BYTES_PER_VOXEL} bytes per voxel (the float32 scalar, the float64 "
        f"`density_scale * density` product, the float32 extinction) plus "
        f"{L.BYTES_PER_RGB_VOXEL} per albedo or emission map; {L.BYTES_PER_PIXEL} bytes per "
        "pixel (the eye ray in float64, the RGB image and transmittance in float32); "
        f"{L.BYTES_PER_TEXEL} bytes per light-buffer texel (direct and indirect light in two "
        f"ping-pong copies) for slicers with a light pass; {L.BYTES_PER_SLICE} bytes per "
        f"slice, plus {L.BYTES_PER_SLICE_TAP} per slice and tap with indirect light. A scene "
        "whose estimate exceeds the machine's physical memory is refused with the estimate, "
        "naming the key of the largest allocation, e.g. "
        "`scene.toml: volume.resolution: 100000^3 voxels need at least 1.6e+16 bytes; the "
        "limit is ...`. A `.npy` file's header is checked the same way before it is read.",
        f"- **Element counts.** Voxels and pixels each index as int32: at most {INT32_MAX}.",
        "", "A scene built or changed in code is checked by the same rules with "
        "`volgi.scene_io.check_limits(scene)`.", ""]


REFERENCE_PAGE = Path(__file__).resolve().parents[1] / "docs" / "SCENE_FORMAT.md"


def write_reference(path: os.PathLike | str = REFERENCE_PAGE) -> Path:
    """Write the reference page atomically (temporary file, then rename), so a
    reader never sees half a page."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(format_reference())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def main(argv: Optional[list[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m volgi.scene_schema",
                                description="Write the scene-format reference page.")
    p.add_argument("--output", default=str(REFERENCE_PAGE), help="page to write")
    p.add_argument("--check", action="store_true",
                   help="only compare: exit 1 when the page differs from the table")
    args = p.parse_args(argv)
    if args.check:
        out = Path(args.output)
        current = out.read_text(encoding="utf-8") if out.exists() else None
        if current != format_reference():
            print(f"{out}: stale; run python -m volgi.scene_schema", file=sys.stderr)
            return 1
        return 0
    print(write_reference(args.output))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
