"""What the lesson notebooks share: where the student's files are, where
pictures go, how big to render, and running the lesson's checks in place.

A notebook starts with ``wb = Workbook(N, globals().get("__file__"))``. The
student's folder is, in order: ``$VOLGI_LESSON_DIR``; the notebook's own
folder, when ``volgi lesson start`` copied it there with the starter files;
the current folder, when it holds them. Without one, the exercises fall back
to the reference and the notebook says so (it still runs, top to bottom).

Environment (the test suite sets all three):

- ``VOLGI_LESSON_DIR``: the student's folder;
- ``VOLGI_LESSON_OUT``: where PNGs go (default: ``pictures/`` in the student's
  folder, else ``out/lessons/lessonNN``);
- ``VOLGI_LESSON_SMALL=1``: tiny renders, for a headless run in seconds.
"""
from __future__ import annotations

import inspect
import os
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from volgi.imageio import save_png, to_srgb_float

from .course import lesson, load_functions, report, run_checks


def small() -> bool:
    """True when the notebook should render tiny images (``VOLGI_LESSON_SMALL=1``)."""
    return os.environ.get("VOLGI_LESSON_SMALL", "") not in ("", "0")


def pick(small_value, full_value):
    """``small_value`` under ``VOLGI_LESSON_SMALL=1``, else ``full_value``."""
    return small_value if small() else full_value


def auto_exposure(image: np.ndarray, target: float = 0.85, percentile: float = 99.5) -> float:
    """An exposure that maps the image's ``percentile`` radiance to ``target``
    (1 for a black image, whose exposure does not matter)."""
    v = float(np.percentile(np.asarray(image, np.float64), percentile))
    return target / v if v > 0 else 1.0


class Picture(os.PathLike):
    """A PNG the notebook saved: a path (``os.fspath``, ``str``) that Jupyter
    shows as the image. :meth:`Workbook.show` displays it when it is saved, so
    a cell shows its figure wherever the call sits; a picture shown already
    is not shown twice when it is also a cell's last value."""

    def __init__(self, path, shown: bool = False):
        self.path, self.shown = Path(path), shown

    def __fspath__(self) -> str:
        return str(self.path)

    def __str__(self) -> str:
        return str(self.path)

    def __repr__(self) -> str:
        return f"Picture({str(self.path)!r})"

    @property
    def name(self) -> str:
        return self.path.name

    def _repr_png_(self):
        return None if self.shown else self.path.read_bytes()


def _in_jupyter() -> bool:
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    shell = get_ipython()
    return shell is not None and hasattr(shell, "kernel")


class Workbook:
    """One lesson's notebook state.

    Parameters
    ----------
    number : int
        The lesson.
    here : str, optional
        The notebook's ``__file__`` (None in Jupyter, where the current folder
        is the notebook's).
    """

    def __init__(self, number: int, here: Optional[str] = None):
        self.lesson = lesson(number)
        self.folder = self._find_folder(here)
        env_out = os.environ.get("VOLGI_LESSON_OUT")
        if env_out:
            self.out = Path(env_out)
        elif self.folder is not None:
            self.out = self.folder / "pictures"
        else:
            self.out = Path("out") / "lessons" / self.lesson.folder
        self.functions, self.problems = ({}, {}) if self.folder is None else \
            load_functions(number, self.folder)
        self.saved: list[Path] = []
        self._noted: set = set()
        where = self.folder if self.folder is not None else "none found (using the reference)"
        print(f"lesson {number}: {self.lesson.title}\n  your files: {where}\n  pictures:   {self.out}")

    def _find_folder(self, here: Optional[str]) -> Optional[Path]:
        env = os.environ.get("VOLGI_LESSON_DIR")
        if env:
            return Path(env)
        candidates = [Path(here).resolve().parent] if here else []
        candidates.append(Path.cwd())
        for c in candidates:
            if all((c / f).is_file() for f in self.lesson.files):
                return c
        return None

    def student(self, name: str, reference: Callable) -> Callable:
        """The student's function ``name``, falling back to ``reference`` while it
        is missing or still raises the starter's ``NotImplementedError`` (said once)."""
        fn = self.functions.get(name)

        def note(why: str):
            if name not in self._noted:
                self._noted.add(name)
                print(f"  {name}: {why}; this cell uses the reference's")

        if fn is None:
            return lambda *a, **k: (note("not found in your files"), reference(*a, **k))[1]

        def run(*args, **kwargs):
            try:
                return fn(*args, **kwargs)
            except NotImplementedError:
                note("not written yet")
                return reference(*args, **kwargs)
        run.__name__ = name
        return run

    def written(self, *names: str) -> bool:
        """True when the student's files define every function in ``names`` and
        none of them is still the starter's (whose body raises
        ``NotImplementedError``); a Warp kernel counts as written when found."""
        for name in names:
            fn = self.functions.get(name)
            if fn is None:
                return False
            try:
                source = inspect.getsource(getattr(fn, "func", fn))
            except (OSError, TypeError):
                continue
            if "raise NotImplementedError" in source:
                return False
        return True

    def check(self) -> list:
        """Run the lesson's checks on the student's files and print the report."""
        if self.folder is None:
            print("no lesson folder: run `volgi lesson start "
                  f"{self.lesson.number} DIR` and this notebook from DIR to check your work")
            return []
        outcomes = run_checks(self.lesson.number, self.folder, pictures=self.out)
        print(report(self.lesson.number, outcomes))
        if _in_jupyter():              # a failed render check's view, shown where it is read
            from IPython.display import Image, display
            for o in outcomes:
                for line in (getattr(o, "detail", None) or "").splitlines():
                    if line.strip().startswith("picture: "):
                        display(Image(filename=line.strip()[len("picture: "):]
                                      .rsplit(" (yours", 1)[0]))
        return outcomes

    # --- pictures ------------------------------------------------------------------

    def _path(self, name: str) -> Path:
        self.out.mkdir(parents=True, exist_ok=True)
        return self.out / name

    def save(self, name: str, image: np.ndarray, exposure: Optional[float] = None) -> Picture:
        """Save one linear-radiance image as sRGB PNG (auto exposure unless given)."""
        exposure = auto_exposure(image) if exposure is None else exposure
        path = save_png(self._path(name), np.asarray(image, np.float32), exposure=exposure)
        return self.show(path, f"(exposure {exposure:.3g})")

    def show(self, path, note: str = "") -> Picture:
        """Record a saved PNG, say where it is, and display it inline in Jupyter."""
        path = Path(path)
        self.saved.append(path)
        print(f"  saved {path}" + (f" {note}" if note else ""))
        shown = _in_jupyter()
        if shown:
            from IPython.display import Image, display
            display(Image(filename=str(path)))
        return Picture(path, shown)

    def panels(self, name: str, images: Sequence[np.ndarray], titles: Sequence[str],
               exposure: Optional[float] = None, title: Optional[str] = None) -> Picture:
        """Images side by side with titles, one shared exposure (so brightness
        compares), saved as one PNG."""
        import matplotlib
        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        exposure = auto_exposure(np.concatenate([np.ravel(i) for i in images])) \
            if exposure is None else exposure
        fig, axes = plt.subplots(1, len(images), figsize=(3.2 * len(images), 3.5), squeeze=False)
        for ax, img, t in zip(axes[0], images, titles):
            ax.imshow(to_srgb_float(img, exposure), interpolation="nearest")
            ax.set_title(t, fontsize=9)
            ax.axis("off")
        fig.suptitle(f"{title or ''}  (exposure {exposure:.3g})".strip(), fontsize=9)
        return self.figure(name, fig)

    def figure(self, name: str, fig) -> Picture:
        """Save a matplotlib figure, close it, and show the PNG (:meth:`show`)."""
        import matplotlib.pyplot as plt

        path = self._path(name)
        if not fig.get_layout_engine():
            fig.tight_layout()
        fig.savefig(path, dpi=100)
        plt.close(fig)
        return self.show(path)

