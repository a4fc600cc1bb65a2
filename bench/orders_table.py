"""The "error by scattering order" table, from the rows of :mod:`bench.orders`.

Pure formatting (no rendering): :mod:`bench.orders` prints it and writes it to
``orders.md``; :mod:`bench.report` and :mod:`bench.report_html` show it in the
bench's ``report.md`` / ``report.html`` when the bench folder holds the study's
results (``<folder>/orders.json``, :func:`load_order_rows`).

One line per scene and method. ``share``: each order's part of the reference's
light (sum of the order's image over the sum of the full image); ``error``:
the relative L2 of the method's part of that order against the reference's
part; ``energy``: the method's part's sum over the reference's; ``noise``: the
relative L2 of the reference part's standard error, its own noise floor (an
error below about twice it cannot be told from a perfect one); "of the image's
error": the part's L2 error over the whole reference image's L2 norm (which
order the image's error comes from: a large relative error of a small part
weighs little).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

from volgi.imageio import write_text_atomic

from .study import load_results

#: the order parts a method is scored on: single scattering (with the light
#: seen unscattered), the second order, the third and higher, the second and
#: higher together, and the whole image
ORDER_PARTS = ("1", "2", "3+", "2+", "all")
#: the orders a reference is split into (each part once)
SPLIT_ORDERS = ("1", "2", "3+")
#: the file :mod:`bench.orders` writes into its ``--out`` folder
ORDERS_STEM = "orders"

HEADER = ["scene", "reference share 1 / 2 / 3+", "reference noise 1 / 2 / 3+", "method",
          "error 1", "error 2", "error 3+", "error 2+", "error, whole image",
          "energy 1 / 2 / 3+ / 2+", "of the image's error 1 / 2 / 3+ / 2+"]


def _f(v, fmt: str = ".3f") -> str:
    return format(v, fmt) if isinstance(v, (int, float)) and math.isfinite(v) else "–"


def _by(rows: list[dict]) -> dict:
    """``{(scene, method): {order: row}}`` of the ok rows."""
    out: dict = {}
    for r in rows:
        if r.get("status", "ok") == "ok" and "order" in r:
            out.setdefault((r["scene"], r["method"]), {})[r["order"]] = r
    return out


def order_table(rows: list[dict]) -> list[list[str]]:
    """The table's body (:data:`HEADER`): per scene its reference's shares and
    noise, then one line per scored method."""
    by = _by(rows)
    body = []
    for scene in sorted({s for s, _ in by}):
        ref = by.get((scene, "pathtrace"), {})
        share = " / ".join(_f(ref.get(o, {}).get("ref_share"), ".2f") for o in SPLIT_ORDERS)
        noise = " / ".join(_f(ref.get(o, {}).get("noise")) for o in SPLIT_ORDERS)
        for method in sorted(m for s, m in by if s == scene and m != "pathtrace"):
            parts = by[(scene, method)]
            err = [_f(parts.get(o, {}).get("rel_l2")) for o in ORDER_PARTS]
            energy = " / ".join(_f(parts.get(o, {}).get("energy"), ".2f") for o in ORDER_PARTS[:4])
            where = " / ".join(_f(parts.get(o, {}).get("of_image")) for o in ORDER_PARTS[:4])
            body.append([scene, share, noise, f"`{method}`", *err, energy, where])
    return body


def markdown_table(rows: list[dict]) -> str:
    """:func:`order_table` as a Markdown table (empty when no rows)."""
    body = order_table(rows)
    if not body:
        return ""
    lines = ["| " + " | ".join(HEADER) + " |", "|" + "|".join("---" for _ in HEADER) + "|"]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in body]
    return "\n".join(lines) + "\n"


def settings_line(rows: list[dict]) -> str:
    """How the rows were made: size, backend, the references' samples."""
    ok = [r for r in rows if r.get("status", "ok") == "ok" and r.get("method") == "pathtrace"]
    if not ok:
        return ""
    a = ok[0].get("args") or {}
    spp = sorted({int(d["spp"]) for r in ok for d in (r.get("depths") or {}).values()
                  if isinstance(d, dict) and isinstance(d.get("spp"), (int, float))})
    spp_s = f"{spp[0]}-{spp[-1]}" if len(spp) > 1 else (str(spp[0]) if spp else "?")
    return (f"{a.get('size', '?')}x{a.get('size', '?')} pixels on `{a.get('backend', '?')}`; "
            f"references: `pathtrace` at `max_depth` 1, 2 and the scene's, each converged to a "
            f"noise floor of {a.get('target_noise', '?')} (at most {a.get('max_spp', '?')} spp; "
            f"{spp_s} spp traced), from independent seeds.")


INTRO = ("Each order's part of the reference is the path tracer's `max_depth` 1 image (single "
         "scattering, with what is seen unscattered), `max_depth` 2 minus 1 (order 2) and the "
         "full image minus `max_depth` 2 (orders 3+), each from its own seeds. `photon_grid` "
         "is split the same way by photon depth (`max_depth` 1, 2 and full in `[render]`, "
         "the same photons); `diffusion` solves every order from 2 up at once, so only its "
         "single scattering and its orders 2+ are scored. Error: relative L2 of the part; "
         "energy: the part's sum over the reference part's; noise: the reference part's "
         "own noise floor; of the image's error: the part's L2 error over the whole "
         "reference image's L2 norm (the whole image's error is that of the parts' "
         "sum, so where they cancel it is smaller than theirs). Made by `python -m bench.orders --out <this folder>`.")


def write_orders_md(folder, rows: list[dict]) -> Path:
    """``<folder>/orders.md``: the intro, how the rows were made, the table."""
    text = "\n".join(["# Error by scattering order", "", INTRO, "", settings_line(rows), "",
                      markdown_table(rows)])
    return write_text_atomic(Path(folder) / f"{ORDERS_STEM}.md", text)


def load_order_rows(folder) -> Optional[list[dict]]:
    """The ok rows of ``<folder>/orders.json``, or None when there is none."""
    path = Path(folder) / f"{ORDERS_STEM}.json"
    if not path.is_file():
        return None
    rows = [r for r in load_results(path)["rows"] if r.get("status", "ok") == "ok"]
    return rows or None


COMPACT_HEADER = ["scene", "reference share 1 / 2 / 3+", "its noise 1 / 2 / 3+",
                  "`photon_grid` error 1 / 2 / 3+", "whole", "energy 1 / 2 / 3+",
                  "of the image's error 1 / 2 / 3+", "`diffusion` error 2+", "whole",
                  "energy 2+"]


def _col(parts: dict, key: str, fmt: str = ".3f") -> str:
    return " / ".join(_f(parts.get(o, {}).get(key), fmt) for o in SPLIT_ORDERS)


def compact_table(rows: list[dict], scenes: Optional[list] = None) -> str:
    """One line a scene, `photon_grid` and `diffusion` side by side (README's
    table), in the order of ``scenes`` (default sorted)."""
    by = _by(rows)
    have = sorted({s for s, _ in by})
    lines = ["| " + " | ".join(COMPACT_HEADER) + " |", "|" + "|".join("---" for _ in COMPACT_HEADER)
             + "|"]
    for s in [x for x in (scenes or have) if x in have]:
        p, g, d = (by.get((s, m), {}) for m in ("pathtrace", "photon_grid", "diffusion"))
        lines.append("| " + " | ".join([
            s, _col(p, "ref_share", ".2f"), _col(p, "noise"), _col(g, "rel_l2"),
            _f(g.get("all", {}).get("rel_l2")), _col(g, "energy", ".2f"), _col(g, "of_image"),
            _f(d.get("2+", {}).get("rel_l2")), _f(d.get("all", {}).get("rel_l2")),
            _f(d.get("2+", {}).get("energy"), ".2f")]) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":     # python -m bench.orders_table FOLDER [SCENE,...]
    import sys
    _rows = load_order_rows(sys.argv[1]) or []
    print(compact_table(_rows, sys.argv[2].split(",") if len(sys.argv) > 2 else None), end="")
