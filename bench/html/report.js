/* report.html: the sortable results table and each scene's plot with its hover panel. */
"use strict";
(function () {
  var data = JSON.parse(document.getElementById("volgi-data").textContent);

  function sortTable(table, col, kind) {
    var body = table.tBodies[0], rows = Array.prototype.slice.call(body.rows);
    var th = table.tHead.rows[0].cells[col];
    var dir = th.getAttribute("data-dir") === "asc" ? "desc" : "asc";
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (c) { c.removeAttribute("data-dir"); });
    th.setAttribute("data-dir", dir);
    function key(r) {
      var v = r.cells[col].getAttribute("data-v");
      if (kind === "n") { var f = parseFloat(v); return isNaN(f) ? Infinity : f; }
      return v.toLowerCase();
    }
    rows.sort(function (a, b) {
      var ka = key(a), kb = key(b), c = ka < kb ? -1 : ka > kb ? 1 : 0;
      if (kind === "n" && (ka === Infinity) !== (kb === Infinity)) return ka === Infinity ? 1 : -1;
      return dir === "asc" ? c : -c;
    });
    rows.forEach(function (r) { body.appendChild(r); });
  }
  document.querySelectorAll("table.sortable").forEach(function (table) {
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th, i) {
      th.addEventListener("click", function () { sortTable(table, i, th.getAttribute("data-kind")); });
    });
  });

  function showRow(panel, p) {
    panel.innerHTML = "";
    var h = document.createElement("p");
    h.className = "row-label";
    h.textContent = p.method + " · " + p.backend + " · " + (p.settings || "-").replace(/;/g, ", ") +
      " — " + p.time_ms.toPrecision(3) + " ms, rel L2 " + p.rel_l2.toPrecision(3);
    panel.appendChild(h);
    [["image", "image"], ["heat", "error map vs pathtrace"]].forEach(function (kv) {
      var fig = document.createElement("figure");
      if (p[kv[0]]) {
        var img = document.createElement("img");
        img.src = p[kv[0]]; img.alt = kv[1]; img.className = "row-" + kv[0];
        fig.appendChild(img);
      }
      var cap = document.createElement("figcaption");
      cap.textContent = p[kv[0]] ? kv[1] : kv[1] + ": not in this folder";
      fig.appendChild(cap);
      panel.appendChild(fig);
    });
  }

  data.scenes.forEach(function (s, i) {
    var plot = document.getElementById("pareto-" + i), panel = document.getElementById("hover-" + i);
    VolgiPareto.draw(plot, s.points, {
      empty: "no timed rows with an error against pathtrace",
      onHover: function (p) { showRow(panel, p); }
    });
    if (s.contact) {
      var img = document.createElement("img");
      img.src = s.contact; img.alt = s.scene + " contact sheet"; img.className = "sheet";
      document.getElementById("contact-" + i).appendChild(img);
    }
  });
})();
