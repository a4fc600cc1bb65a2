"""What every checker shares: the verdicts and the comparison that finds them.

A check either returns a :class:`Passed` (its largest error and what was
allowed) or raises a :class:`CheckFailed` naming the case, the exact inputs of
the failing element, which output was wrong and by how much, and a hint that
fits the failure. A student's function that still raises the starter's
``NotImplementedError`` gives :class:`NotDone`.

Messages describe what went wrong, never the reference's formula: hints name
the idea (what a transparent slice must do, where float32 cancels), not the
expression that fixes it.

Tolerances are derived, not picked: :data:`EPS32` is float32's unit roundoff
times two (the spacing of floats at 1), and each checker states how many such
roundings its correct answers may accumulate.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

#: float32 machine epsilon, 2**-23: the gap between 1 and the next float32.
EPS32 = float(np.finfo(np.float32).eps)
#: float64 machine epsilon, 2**-52.
EPS64 = float(np.finfo(np.float64).eps)


# --- verdicts -------------------------------------------------------------------


@dataclass
class Passed:
    """A check that passed: ``summary`` says what was measured, e.g. "largest
    relative error 1.2e-07 (allowed 4.8e-07) over 2060 values"."""

    check: str
    summary: str
    largest: float = 0.0

    def __str__(self) -> str:
        return f"PASS {self.check}: {self.summary}"


class CheckFailed(AssertionError):
    """A check that failed, with everything a student needs to find the bug.

    Parameters
    ----------
    check : str
        The check's name (``"composite_under"``).
    case : str
        The failing case in words (``"transparent slice (alpha = 0)"``).
    inputs : dict, optional
        Input name -> exact value (as :func:`exact` writes it) of the failing element.
    output : str, optional
        Which output was wrong (``"C[pixel 5, channel 0]"``).
    got, expected : str, optional
        The student's and the reference's value there, exact.
    error : str, optional
        By how much, against what was allowed.
    hint : str, optional
        What the failure suggests (never the formula).
    """

    def __init__(self, check: str, case: str, *, inputs: Optional[dict] = None,
                 output: Optional[str] = None, got: Optional[str] = None,
                 expected: Optional[str] = None, error: Optional[str] = None,
                 hint: Optional[str] = None, detail: Optional[str] = None):
        self.check, self.case, self.inputs = check, case, dict(inputs or {})
        self.output, self.got, self.expected = output, got, expected
        self.error, self.hint, self.detail = error, hint, detail
        super().__init__(self.message())

    def message(self) -> str:
        lines = [f"FAIL {self.check}: {self.case}"]
        if self.inputs:
            lines.append("  inputs: " + ", ".join(f"{k} = {v}" for k, v in self.inputs.items()))
        if self.output is not None:
            lines.append(f"  output {self.output} = {self.got}, expected {self.expected}"
                         + (f" ({self.error})" if self.error else ""))
        if self.detail:
            lines.append(f"  {self.detail}")
        if self.hint:
            lines.append(f"  hint: {self.hint}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.message()


class NotDone(CheckFailed):
    """The student's function still raises the starter's ``NotImplementedError``."""

    def __init__(self, check: str, function: str):
        super().__init__(check, f"{function} is not written yet (the starter's TODO)",
                         hint=f"fill in {function} in its starter file, then check again")


def error_text(e: BaseException) -> str:
    """An exception's whole message (Warp's compile errors carry the reason on
    their last lines), its lines kept, indented under the check's line."""
    text = str(e).strip() or type(e).__name__
    lines = [ln.rstrip() for ln in text.splitlines() if ln.strip()]
    return "\n    ".join(lines)


# --- exact numbers --------------------------------------------------------------


def exact(x) -> str:
    """Shortest text that reads back to exactly ``x`` (float32 stays float32).

    Arrays of up to 8 elements are written out; longer ones by shape and dtype.
    """
    if isinstance(x, (bool, np.bool_)):
        return str(bool(x))
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    arr = np.asarray(x)
    if arr.ndim == 0:
        v = arr[()]
        if isinstance(v, np.floating):
            if not np.isfinite(v):
                return str(float(v))
            if v != 0 and not 1e-4 <= abs(v) < 1e7:
                return np.format_float_scientific(v, unique=True, trim="-")
            return np.format_float_positional(v, unique=True, trim="-")
        return repr(v)
    if arr.size <= 8:
        return "[" + ", ".join(exact(v) for v in arr.reshape(-1)) + "]"
    return f"<{arr.dtype} array of shape {arr.shape}>"


def short(x, digits: int = 3) -> str:
    """A number for the eye (``1.2e-07``); use :func:`exact` for inputs."""
    x = float(x)
    return f"{x:.{digits}g}"


def index_text(name: str, idx: tuple, axes: Sequence[str] = ()) -> str:
    """``C[pixel 5, channel 0]`` from ``("C", (5, 0), ("pixel", "channel"))``."""
    if not idx:
        return name
    parts = [f"{a} {i}" if a else str(i) for a, i in zip(list(axes) + [""] * len(idx), idx)]
    return f"{name}[{', '.join(parts)}]"


# --- calling the student ---------------------------------------------------------


def call(check: str, case: str, fn: Callable, *args, inputs: Optional[dict] = None,
         hint: Optional[str] = None, **kwargs):
    """Call a student's function; its exceptions become failures of ``case``
    (with ``hint``, when the case suggests why it raised).

    Floating-point warnings are silenced (a NaN is judged in the output, where
    the message can say which element).
    """
    try:
        with np.errstate(all="ignore"):
            return fn(*args, **kwargs)
    except NotImplementedError as e:      # the starter names its function in the message
        raise NotDone(check, str(e) or getattr(fn, "__name__", "the function")) from None
    except CheckFailed:
        raise
    except Exception as e:  # the student's bug, reported as the case it broke
        raise CheckFailed(check, case, inputs=inputs, hint=hint,
                          detail=f"raised {type(e).__name__}: {error_text(e)}"
                          ) from e


def as_array(check: str, case: str, name: str, value, shape=None, dtype=None) -> np.ndarray:
    """The student's output as an array of the expected shape and dtype."""
    try:
        arr = np.asarray(value)
    except Exception as e:
        raise CheckFailed(check, case, detail=f"{name} is not an array ({type(e).__name__})") from e
    if shape is not None and arr.shape != tuple(shape):
        try:
            np.broadcast_to(arr, shape)
            ok = arr.size == int(np.prod(shape))
        except ValueError:
            ok = False
        if not ok:
            raise CheckFailed(check, case, detail=f"{name} has shape {arr.shape}, expected "
                              f"{tuple(shape)}")
        arr = arr.reshape(shape)
    if dtype is not None and arr.dtype != np.dtype(dtype):
        raise CheckFailed(check, case, detail=f"{name} is {arr.dtype}, expected "
                          f"{np.dtype(dtype).name}",
                          hint="keep the working precision: a GPU has no float64 to fall back on"
                          if np.dtype(dtype) == np.float32 else None)
    return arr


#: the hint when no known mistake matches the wrong value (the inputs are printed exactly)
UNMATCHED_HINT = ("no common mistake gives this value: call your function on the inputs above "
                  "(printed exactly, so they reproduce it) and follow it step by step")


#: the hint when an answer is right to float32 where the check asks for float64
PRECISION_HINT = ("your value is right to float32's precision, but this check asks for float64 "
                  "(the exercise says so): a float32 step somewhere (an array or a constant) "
                  "rounds it; compute in float64")


def _float32_only(allowed: float, err: float, scale: float) -> bool:
    """True when what is allowed is float64's rounding and the error about
    float32's, both on the scale of the expected values."""
    return bool(scale > 0 and np.isfinite(err) and allowed < 1e-9 * scale and
                err <= 64 * EPS32 * scale)


# --- comparison ------------------------------------------------------------------


@dataclass
class Tolerance:
    """``|got - want| <= atol + rtol * scale``; ``scale`` is ``|want|`` unless given
    (e.g. the light entering a slice, for an attenuated value)."""

    rtol: float = 0.0
    atol: float = 0.0
    why: str = ""

    def allowed(self, want: np.ndarray, scale: Optional[np.ndarray] = None) -> np.ndarray:
        ref = np.abs(want) if scale is None else np.abs(scale)
        return self.atol + self.rtol * ref

    def describe(self) -> str:
        parts = []
        if self.rtol:
            parts.append(f"{short(self.rtol, 2)} relative")
        if self.atol:
            parts.append(f"{short(self.atol, 2)} absolute")
        return " + ".join(parts) or "exact"


@dataclass
class Comparison:
    """The result of :func:`compare`: the largest error (relative to the scale when
    ``rtol`` is set, else absolute) and how many values were compared."""

    largest: float = 0.0
    count: int = 0
    notes: list = field(default_factory=list)

    def add(self, other: "Comparison") -> "Comparison":
        self.largest = max(self.largest, other.largest)
        self.count += other.count
        return self


def compare(check: str, case: str, name: str, got, want, tol: Tolerance, *,
            scale=None, axes: Sequence[str] = (), inputs_at: Optional[Callable] = None,
            hint: Optional[Callable[[tuple, float, float], Optional[str]]] = None) -> Comparison:
    """Compare a student's output with the expected one, element by element.

    Parameters
    ----------
    got, want : array_like
        Same shape (``got`` is reshaped when it has the same size).
    tol : Tolerance
    scale : array_like, optional
        What ``rtol`` is relative to, broadcast to ``want`` (default ``|want|``).
    axes : sequence of str
        Names of the axes, for the message (``("pixel", "channel")``).
    inputs_at : callable, optional
        ``inputs_at(index) -> dict`` of the exact inputs behind element ``index``.
    hint : callable, optional
        ``hint(index, got_value, want_value) -> str or None``.

    Raises
    ------
    CheckFailed
        At the worst element (non-finite values first), with its inputs.
    """
    want = np.asarray(want)
    got = as_array(check, case, name, got, shape=want.shape)
    g64, w64 = got.astype(np.float64), want.astype(np.float64)
    sc = None if scale is None else np.broadcast_to(np.asarray(scale, np.float64), w64.shape)
    allowed = tol.allowed(w64, sc)
    with np.errstate(invalid="ignore", over="ignore"):
        err = np.abs(g64 - w64)
    bad_finite = ~np.isfinite(g64) & np.isfinite(w64)
    ratio = np.where(bad_finite, np.inf, err / np.where(allowed > 0, allowed, np.inf))
    ratio = np.where((err == 0) & ~bad_finite, 0.0, ratio)
    ratio = np.where(np.isnan(ratio), np.inf, ratio)
    denom = (np.abs(w64) if sc is None else np.abs(sc)) if tol.rtol else np.ones_like(w64)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(err == 0, 0.0, err / np.where(denom > 0, denom, np.nan))
    rel = np.where(np.isnan(rel), err, rel)
    if ratio.size and float(ratio.max()) > 1.0:
        flat = int(np.argmax(ratio))
        idx = np.unravel_index(flat, ratio.shape) if ratio.ndim else ()
        idx = tuple(int(i) for i in idx)
        gv, wv = got[idx] if idx else got[()], want[idx] if idx else want[()]
        kind = "relative error" if tol.rtol else "error"
        if not np.isfinite(g64[idx] if idx else g64[()]):
            error = f"not finite; allowed {tol.describe()}"
        else:
            error = f"{kind} {short(rel[idx] if idx else rel[()])}, allowed {tol.describe()}"
            if tol.why:
                error += f" ({tol.why})"
        said = hint(idx, float(gv), float(wv)) if hint else None
        at = idx if idx else ()
        local = float(np.abs(sc[at] if sc is not None else w64[at])) if tol.rtol else 0.0
        if _float32_only(float(allowed[at]), float(err[at]), local or float(np.abs(w64).max())):
            said = PRECISION_HINT
        raise CheckFailed(check, case, inputs=inputs_at(idx) if inputs_at else None,
                          output=index_text(name, idx, axes), got=exact(gv), expected=exact(wv),
                          error=error, hint=said if said or not inputs_at else UNMATCHED_HINT)
    finite = rel[np.isfinite(rel)]
    return Comparison(float(finite.max()) if finite.size else 0.0, int(want.size))


def summary(comp: Comparison, tol: Tolerance, what: str = "values") -> str:
    """``largest relative error 1.2e-07 (allowed 4.8e-07) over 2060 values``."""
    kind = "relative error" if tol.rtol else "error"
    return (f"largest {kind} {short(comp.largest, 2)} (allowed {tol.describe()}) over "
            f"{comp.count} {what}")


def require(check: str, case: str, ok: bool, detail: str, hint: Optional[str] = None,
            inputs: Optional[dict] = None) -> None:
    """Fail ``case`` with ``detail`` unless ``ok``."""
    if not ok:
        raise CheckFailed(check, case, inputs=inputs, detail=detail, hint=hint)


def matches(got, candidate, rtol: float) -> bool:
    """True where a student's value equals what a known mistake would give
    (used to choose the hint that fits)."""
    with np.errstate(all="ignore"):
        g, c = np.asarray(got, np.float64), np.asarray(candidate, np.float64)
        if np.isnan(g).any() or np.isnan(c).any():
            return bool(np.array_equal(np.isnan(g), np.isnan(c)) and
                        np.allclose(g[~np.isnan(g)], c[~np.isnan(c)], rtol=rtol, atol=0))
        return bool(np.allclose(g, c, rtol=rtol, atol=1e-30))


#: A lesson's checks: ``(check function, names of the student functions it takes)``.
CheckTable = Sequence[tuple[Callable[..., Passed], tuple[str, ...]]]
