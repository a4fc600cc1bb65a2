/* The error-against-time plot, shared by report.html and `volgi explore`.
 * VolgiPareto.draw(container, points, opts) draws an SVG: time (ms) on a log x
 * axis, relative L2 against the path-traced truth on a log y axis, one colour
 * per method, the Pareto front joined. Hovering a point calls opts.onHover(p)
 * (the nearest point within 12 px); opts.current = {time_ms, rel_l2, label} is
 * drawn as a ring (the explorer's setting). Plain JavaScript, no library. */
"use strict";
var VolgiPareto = (function () {
  var NS = "http://www.w3.org/2000/svg";
  var PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
                 "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#393b79", "#637939"];
  function el(name, attrs, parent) {
    var e = document.createElementNS(NS, name);
    for (var k in attrs) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  }
  function decades(lo, hi) {
    var out = [];
    for (var e = Math.floor(Math.log10(lo)); e <= Math.ceil(Math.log10(hi)); e++) out.push(Math.pow(10, e));
    return out;
  }
  function fmt(v) { return v >= 1000 || v < 0.01 ? v.toExponential(0) : String(+v.toPrecision(2)); }
  function draw(container, points, opts) {
    opts = opts || {};
    var W = opts.width || 560, H = opts.height || 320, L = 56, R = 130, T = 12, B = 40;
    container.innerHTML = "";
    var all = points.slice();
    if (opts.current && opts.current.time_ms > 0 && opts.current.rel_l2 > 0) all.push(opts.current);
    var svg = el("svg", {width: W, height: H, viewBox: "0 0 " + W + " " + H, "class": "pareto-svg"}, container);
    if (!all.length) {
      var t = el("text", {x: W / 2, y: H / 2, "text-anchor": "middle", "class": "empty"}, svg);
      t.textContent = opts.empty || "no points";
      return {svg: svg, points: []};
    }
    var xs = all.map(function (p) { return p.time_ms; }), ys = all.map(function (p) { return p.rel_l2; });
    var x0 = Math.min.apply(null, xs) / 1.5, x1 = Math.max.apply(null, xs) * 1.5;
    var y0 = Math.min.apply(null, ys) / 1.5, y1 = Math.max.apply(null, ys) * 1.5;
    function X(v) { return L + (Math.log(v / x0) / Math.log(x1 / x0)) * (W - L - R); }
    function Y(v) { return H - B - (Math.log(v / y0) / Math.log(y1 / y0)) * (H - T - B); }
    el("rect", {x: L, y: T, width: W - L - R, height: H - T - B, "class": "frame"}, svg);
    decades(x0, x1).forEach(function (v) {
      if (v < x0 || v > x1) return;
      el("line", {x1: X(v), x2: X(v), y1: T, y2: H - B, "class": "grid"}, svg);
      el("text", {x: X(v), y: H - B + 14, "text-anchor": "middle", "class": "tick"}, svg).textContent = fmt(v);
    });
    decades(y0, y1).forEach(function (v) {
      if (v < y0 || v > y1) return;
      el("line", {x1: L, x2: W - R, y1: Y(v), y2: Y(v), "class": "grid"}, svg);
      el("text", {x: L - 4, y: Y(v) + 4, "text-anchor": "end", "class": "tick"}, svg).textContent = fmt(v);
    });
    el("text", {x: (L + W - R) / 2, y: H - 6, "text-anchor": "middle", "class": "label"}, svg).textContent = "time (ms, log)";
    el("text", {x: 12, y: (T + H - B) / 2, "text-anchor": "middle", "class": "label",
                transform: "rotate(-90 12 " + (T + H - B) / 2 + ")"}, svg).textContent = "rel L2 vs pathtrace (log)";
    var front = points.filter(function (p) { return p.front; }).sort(function (a, b) { return a.time_ms - b.time_ms; });
    if (front.length > 1)
      el("polyline", {points: front.map(function (p) { return X(p.time_ms) + "," + Y(p.rel_l2); }).join(" "),
                      "class": "front"}, svg);
    var colours = {}, n = 0;
    points.forEach(function (p) { if (!(p.method in colours)) colours[p.method] = PALETTE[n++ % PALETTE.length]; });
    var marks = points.map(function (p, i) {
      var c = el("circle", {cx: X(p.time_ms), cy: Y(p.rel_l2), r: p.front ? 5 : 4, fill: colours[p.method],
                            "class": "point" + (p.front ? " on-front" : ""), "data-index": i}, svg);
      el("title", {}, c).textContent = p.method + " " + p.backend + " " + (p.settings || "") +
        "\n" + p.time_ms.toPrecision(3) + " ms, rel L2 " + p.rel_l2.toPrecision(3);
      return c;
    });
    if (opts.current && opts.current.time_ms > 0 && opts.current.rel_l2 > 0) {
      var cur = el("circle", {cx: X(opts.current.time_ms), cy: Y(opts.current.rel_l2), r: 8, "class": "current"}, svg);
      el("title", {}, cur).textContent = opts.current.label || "current setting";
    }
    var legend = el("g", {"class": "legend"}, svg), ly = T + 12;
    Object.keys(colours).forEach(function (m) {
      el("circle", {cx: W - R + 12, cy: ly - 4, r: 4, fill: colours[m]}, legend);
      el("text", {x: W - R + 20, y: ly, "class": "tick"}, legend).textContent = m;
      ly += 13;
    });
    var active = null;
    svg.addEventListener("mousemove", function (ev) {
      var box = svg.getBoundingClientRect(), mx = ev.clientX - box.left, my = ev.clientY - box.top;
      var best = null, bd = 144;
      points.forEach(function (p, i) {
        var dx = X(p.time_ms) - mx, dy = Y(p.rel_l2) - my, d = dx * dx + dy * dy;
        if (d < bd) { bd = d; best = i; }
      });
      if (best === null || best === active) return;
      if (active !== null) marks[active].classList.remove("hovered");
      active = best;
      marks[best].classList.add("hovered");
      if (opts.onHover) opts.onHover(points[best], best);
    });
    return {svg: svg, points: marks, colours: colours};
  }
  return {draw: draw};
})();
