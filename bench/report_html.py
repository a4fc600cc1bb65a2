"""``report.html``: the bench's results as one self-contained page.

Written beside ``report.md`` by :func:`bench.report.write_report` (so by every
``volgi bench`` run and by ``bench.merge``). It opens from disk with no server
and no network: the styles, the scripts (``bench/html/``) and every image are
inside the file, images as base64 PNG data. It holds

- first, which method for a budget (:mod:`bench.recommend`: the same
  answers as ``report.md`` opens with) and the time-to-error table;
- the error by scattering order, when the folder holds :mod:`bench.orders`'s
  results (``orders.json``);
- the results table, sortable by any column (click its header), every error
  against the full truth (``pathtrace``), single scattering's against
  ``raymarch_single`` in a column of its own;
- per scene, the error-against-time plot (against the path-traced truth,
  log-log, the Pareto front joined), where hovering a point shows that row's
  image and its error map, drawn as the contact sheets draw them
  (:mod:`bench.contact`: the scene's display exposure, the fixed log scale);
- the contact sheets;
- the environment record (commit, CPU, libraries, the bench's configuration).

``python -m bench.report_html DIR`` writes it for a bench folder already there.
The plot script is shared with ``volgi explore``, which serves it from this
package.
"""
from __future__ import annotations

import html
import json
import math
import sys
from importlib import resources
from pathlib import Path
from typing import Optional

import numpy as np

from measure.metrics import exposure_for, pareto_front
from volgi.imageio import write_text_atomic

from .orders_table import HEADER as ORDERS_HEADER, INTRO as ORDERS_INTRO, load_order_rows, \
    order_table, settings_line
from .plots import SINGLE_REFERENCE, TIMED_ROLES
from .recommend import (CHECK_HEADER, RECOMMEND_HEADER, TIME_TO_ERROR_HEADER, by_scene, intro,
                        load_checks, pick_cells, recommend, sentence, time_to_error)
from .contact import HEAT_RANGE
from .store import _decode_row
from .thumbnails import file_url as _file_url, row_images

#: The results table's columns: (header, row key, kind).
COLUMNS = (("scene", "scene", "s"), ("method", "method", "s"), ("backend", "backend", "s"),
           ("role", "role", "s"), ("settings", "settings_str", "s"),
           ("time median (ms)", "time_median", "ms"),
           ("reuse (ms)", "time_reuse", "ms"),
           ("build (ms)", "time_build", "ms"),
           ("rel L2 vs pathtrace (full truth)", "pt_rel_l2", "g"),
           ("PSNR dB", "pt_psnr", "f1"), ("SSIM", "pt_ssim", "f3"),
           ("ΔE00 mean", "pt_de_mean", "f2"),
           ("single scattering only: rel L2 vs raymarch_single", "single_rel_l2", "g"),
           ("flicker", "stability_rel_l2", "g"), ("status", "status", "s"))


def load_rows(folder) -> list[dict]:
    """The rows of a bench folder's ``results.json`` with its journal replayed
    (read only: the folder's lock is not taken)."""
    folder = Path(folder)
    data = json.loads((folder / "results.json").read_text(encoding="utf-8"))
    rows = {r["key"]: _decode_row(r) for r in data.get("rows", [])}
    journal = folder / "results.journal.jsonl"
    if journal.is_file():
        for line in journal.read_text(encoding="utf-8").splitlines():
            try:
                r = _decode_row(json.loads(line))
            except json.JSONDecodeError:
                continue
            rows[r["key"]] = r
    return list(rows.values())


def _num(v) -> Optional[float]:
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) and v > 0 else None


def pareto_points(rows: list[dict], scene: str) -> list[dict]:
    """The error-time points of ``scene``: timed rows with a time and an error
    against ``pathtrace``; ``front`` marks the Pareto front."""
    pts = [r for r in rows if r.get("scene") == scene and r.get("status") == "ok"
           and r.get("role") in TIMED_ROLES and _num(r.get("time_median"))
           and _num(r.get("pt_rel_l2"))]
    front = set(pareto_front([r["time_median"] for r in pts], [r["pt_rel_l2"] for r in pts]))
    return [dict(key=r["key"], method=r["method"], backend=r["backend"], role=r["role"],
                 settings=r.get("settings_str", ""), time_ms=r["time_median"] * 1e3,
                 rel_l2=r["pt_rel_l2"], front=i in front) for i, r in enumerate(pts)]


def _scene_data(out: Path, scene: str, rows: list[dict], meta: dict) -> dict:
    ref = out / "images" / scene / "ref_pathtrace.npy"
    truth = np.load(ref).astype(np.float64) if ref.is_file() else None
    exposure = (meta.get("scenes", {}).get(scene, {}) or {}).get("exposure")
    if not isinstance(exposure, (int, float)):
        exposure = exposure_for(truth) if truth is not None else 1.0
    points = pareto_points(rows, scene)
    by_key = {r["key"]: r for r in rows}
    for p in points:
        p.update(row_images(out, by_key[p["key"]], truth, exposure))
    return dict(scene=scene, points=points, exposure=exposure,
                contact=_file_url(out / f"contact_{scene}.png"))


def _cell(v, kind: str) -> tuple[str, str]:
    """``(shown text, sort value)`` of a table cell."""
    if kind == "s" or not isinstance(v, (int, float)) or isinstance(v, bool):
        text = "" if v is None else str(v)
        return text.replace(";", ", "), text
    if not math.isfinite(v):
        return str(v), "1e308" if v > 0 else "-1e308"
    if kind == "ms":
        return f"{v * 1e3:.3g}", repr(float(v))
    return (f"{v:.3g}" if kind == "g" else f"{v:.{kind[1]}f}"), repr(float(v))


def _single(r: dict) -> dict:
    """The row with ``single_rel_l2``: its error against ``raymarch_single`` where
    that is what it is scored against (single scattering only), else none."""
    return {**r, "single_rel_l2": r.get("ref_rel_l2") if r.get("ref_name") == SINGLE_REFERENCE
            else None}


def md_inline(text: str) -> str:
    """A table cell of the markdown report as HTML (escaped; ``**b**`` and `` `c` ``)."""
    import re
    t = html.escape(str(text))
    t = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", t)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", t)


def plain_table(header: list[str], body: list[list[str]], table_id: str, cls: str = "") -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    rows = "".join("<tr>" + "".join(f"<td>{md_inline(c)}</td>" for c in r) + "</tr>"
                   for r in body)
    c = f' class="{cls}"' if cls else ""
    return (f'<table id="{table_id}"{c}><thead><tr>{head}</tr></thead>'
            f"<tbody>{rows}</tbody></table>")


def recommendation_html(out: Path, rows: list[dict]) -> str:
    """The section the page opens with: which method for a budget, per scene
    (:func:`bench.recommend.recommend`, as ``report.md`` has it)."""
    checks = load_checks(out)
    header = RECOMMEND_HEADER + ([CHECK_HEADER] if checks is not None else [])
    parts = [f'<section id="recommendation"><h2>Which method for a budget</h2>'
             f"<p>{md_inline(intro(rows))}</p>"]
    for i, (scene, picks) in enumerate(by_scene(recommend(rows)).items()):
        parts.append(f'<h3>{html.escape(scene)}</h3><p class="answer">{md_inline(sentence(picks))}'
                     f"</p>" + plain_table(header, [pick_cells(p, checks) for p in picks],
                                           f"recommend-{i}", "recommend"))
    return "".join(parts) + "</section>"


def time_to_error_html(rows: list[dict]) -> str:
    return ('<section id="time-to-error"><h2>Time to reach an error</h2><p class="hint">Fastest '
            "run of each method within each budget of relative L2 against the path-traced "
            "truth; the path tracer's own time extrapolated from its reference.</p>"
            + plain_table(TIME_TO_ERROR_HEADER, time_to_error(rows), "time-to-error-table")
            + "</section>")


def orders_html(out: Path) -> str:
    """The error by scattering order (:mod:`bench.orders_table`), or nothing
    when the folder holds no ``orders.json``."""
    rows = load_order_rows(out)
    if not rows:
        return ""
    return ('<section id="orders"><h2>Error by scattering order</h2>'
            f'<p class="hint">{md_inline(ORDERS_INTRO)} {md_inline(settings_line(rows))}</p>'
            + plain_table(ORDERS_HEADER, order_table(rows), "orders-table") + "</section>")


def results_table(rows: list[dict]) -> str:
    rows = [_single(r) for r in rows]
    head = "".join(f'<th data-kind="{"s" if k == "s" else "n"}">{html.escape(h)}</th>'
                   for h, _, k in COLUMNS)
    body = []
    for r in sorted(rows, key=lambda r: (r.get("scene", ""), r.get("role", ""), r["method"])):
        cells = [_cell(r.get(key), kind) for _, key, kind in COLUMNS]
        body.append("<tr>" + "".join(f'<td data-v="{html.escape(v)}">{html.escape(t)}</td>'
                                     for t, v in cells) + "</tr>")
    return (f'<table id="results" class="sortable"><thead><tr>{head}</tr></thead>'
            f'<tbody>{"".join(body)}</tbody></table>')


def environment(meta: dict) -> str:
    items = [("git commit", meta.get("git_commit")), ("CPU", meta.get("cpu"))]
    items += [(f"version: {k}", v) for k, v in sorted((meta.get("versions") or {}).items())]
    items += [(f"config: {k}", v) for k, v in sorted((meta.get("config") or {}).items())]
    items += [(f"timing: {k}", v) for k, v in sorted((meta.get("timing") or {}).items())]
    rows = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(json.dumps(v, default=str) if isinstance(v, (dict, list)) else str(v))}</td></tr>"
                   for k, v in items if v not in (None, ""))
    return f'<table id="environment">{rows}</table>'


def _asset(name: str) -> str:
    return resources.files("bench").joinpath("html", name).read_text(encoding="utf-8")


def _script_json(obj) -> str:
    """JSON for a ``<script type="application/json">`` (``</`` cannot end it early)."""
    text = json.dumps(obj, allow_nan=False, default=str)
    return text.replace("</", "<\\/").replace("<!--", "<\\!--")


def _finite(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    return obj


def render_html(out, rows: list[dict], meta: dict) -> str:
    out = Path(out)
    scenes = sorted({r["scene"] for r in rows if r.get("scene")})
    data = _finite(dict(scenes=[_scene_data(out, s, rows, meta) for s in scenes],
                        heat_range=list(HEAT_RANGE)))
    summary = _file_url(out / "contact_sheet.png")
    sections = "".join(
        f'<section class="scene" data-scene="{html.escape(s)}"><h2>{html.escape(s)}</h2>'
        f'<div class="pareto-row"><div class="pareto" id="pareto-{i}"></div>'
        f'<div class="hover" id="hover-{i}"><p class="hint">hover a point: its image and '
        f'error map</p></div></div><div class="contact" id="contact-{i}"></div></section>'
        for i, s in enumerate(scenes))
    summary_html = (f'<h2>Contact sheet, every scene</h2><img class="sheet" alt="contact sheet" '
                    f'src="{summary}">' if summary else "")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>volgi bench report</title>
<style>{_asset("report.css")}</style></head>
<body>
<h1>volgi bench report</h1>
{recommendation_html(out, rows)}
{time_to_error_html(rows)}
{orders_html(out)}
<h2>Results</h2>
<p>{len(rows)} rows, {len(scenes)} scenes; commit {html.escape(str(meta.get("git_commit", "?")))}.
Errors are relative L2 (scikit-image <code>normalized_root_mse</code>); error maps are
<code>|L - L_ref| / L_99.5(pathtrace)</code> on luminance, log scale {HEAT_RANGE[0]:g} to
{HEAT_RANGE[1]:g} of display white, as on the contact sheets. <code>report.md</code> beside
this file has every table.</p>
<p class="hint">Click a column header to sort.</p>
{results_table(rows)}
{sections}
{summary_html}
<h2>Environment</h2>
{environment(meta)}
<script type="application/json" id="volgi-data">{_script_json(data)}</script>
<script>{_asset("pareto.js")}</script>
<script>{_asset("report.js")}</script>
</body></html>
"""


def write_report_html(out, rows: list[dict], meta: dict) -> Path:
    """Write ``report.html`` into ``out`` (atomically)."""
    return write_text_atomic(Path(out) / "report.html", render_html(out, rows, meta))


def main(argv=None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if len(args) != 1:
        print("usage: python -m bench.report_html BENCH_DIR", file=sys.stderr)
        return 2
    out = Path(args[0])
    try:
        data = json.loads((out / "results.json").read_text(encoding="utf-8"))
        path = write_report_html(out, load_rows(out), data.get("meta", {}))
    except (OSError, ValueError, KeyError) as exc:
        print(f"bench.report_html: {out}: {exc}", file=sys.stderr)
        return 2
    print(f"bench.report_html: -> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
