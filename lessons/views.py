"""What a render-level check shows: your image, the reference's, and where they differ.

Every check that renders with a student's function compares the two images
through :func:`compare_images`, which also writes them side by side, as
``yours / reference / difference``, one shared exposure for the first two and
a colour bar on the third (the difference as a fraction of the reference's
brightest pixel, the scale the tolerance is on): every failing case, and the
first case of a check that passes. The PNG goes to the folder
:func:`pictures_to` names (``volgi lesson check`` names the lesson folder's
``pictures/``); a failure's message says where to look.
"""
from __future__ import annotations

import re
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import Optional

import numpy as np

from volgi.imageio import to_srgb_float

from .checking import CheckFailed, Comparison, Tolerance, compare

_SINK: ContextVar[Optional[tuple]] = ContextVar("lessons_views_sink", default=None)


@contextmanager
def pictures_to(folder):
    """Write the checks' views into ``folder`` inside the ``with`` block (None: none)."""
    token = _SINK.set(None if folder is None else (Path(folder), set()))
    try:
        yield
    finally:
        _SINK.reset(token)


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")[:60]


def write_view(path, yours: np.ndarray, reference: np.ndarray, title: str,
               tol: Optional[Tolerance] = None) -> Path:
    """Save ``yours / reference / difference`` as one PNG; returns its path.

    The difference is ``max over channels |yours - reference|`` divided by the
    reference's brightest pixel; the colour bar's top is the tolerance's
    relative bound when it is larger than the largest difference, so an image
    within it looks dark and one outside it bright.
    """
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from .workbook import auto_exposure

    yours = np.nan_to_num(np.asarray(yours, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    ref = np.asarray(reference, np.float64)
    peak = float(ref.max()) if ref.size and ref.max() > 0 else 1.0
    diff = np.abs(yours - ref).max(axis=-1) / peak
    exposure = auto_exposure(ref)
    fig, axes = plt.subplots(1, 3, figsize=(9.6, 3.4))
    for ax, img, name in ((axes[0], yours, "yours"), (axes[1], ref, "reference")):
        ax.imshow(to_srgb_float(img.astype(np.float32), exposure), interpolation="nearest")
        ax.set_title(name, fontsize=9)
        ax.axis("off")
    top = max(float(diff.max()), tol.rtol if tol is not None and tol.rtol else 0.0, 1e-12)
    im = axes[2].imshow(diff, cmap="magma", vmin=0.0, vmax=top, interpolation="nearest")
    axes[2].set_title("|yours - reference| / brightest", fontsize=9)
    axes[2].axis("off")
    fig.colorbar(im, ax=axes[2], fraction=0.046, pad=0.04)
    fig.suptitle(f"{title}  (exposure {exposure:.3g})", fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(path)
    return path


def compare_images(check: str, case: str, got, want, tol: Tolerance, *, hint=None,
                   axes=("row", "column", "channel")) -> Comparison:
    """:func:`lessons.checking.compare` of two images on the scale of the
    reference's brightest pixel. Where a folder is set, the view is written for
    every failing case and for the first passing case of each check (a view
    takes longer to draw than a small render, and passing cases look alike)."""
    want = np.asarray(want)
    sink = _SINK.get()

    def view():
        folder, written = sink
        written.add(check)
        return write_view(folder / f"check_{_slug(check)}_{_slug(case)}.png", got, want,
                          f"{check}: {case}", tol)
    try:
        comp = compare(check, case, "image", got, want, tol,
                       scale=np.full(want.shape, float(want.max())), axes=axes, hint=hint)
    except CheckFailed as e:
        if sink is not None:
            e.detail = ((e.detail + "\n  ") if e.detail else "") + \
                f"picture: {view()} (yours / reference / difference)"
            e.args = (e.message(),)
        raise
    if sink is not None and check not in sink[1]:
        view()
    return comp
