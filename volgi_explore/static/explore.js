/* volgi explore: the page's controls, its long poll and the latency it measures.
 * Every control change sends the whole setting with a new sequence number; the
 * server renders only a tab's newest. Latency is measured here, in the browser:
 * from the input event to the frame after the new image is decoded and set. */
"use strict";
(function () {
  var TOKEN = document.body.getAttribute("data-token");
  var $ = function (id) { return document.getElementById(id); };
  var S = window.volgiState = {
    session: null, seq: 0, version: 0, sent: {}, latencies: [], shownSeq: -1,
    options: null, lightMoved: false, orbitMoved: false, needDefaults: false, pareto: null,
    views: 0, errors: 0
  };

  function post(url, body) {
    return fetch(url, {method: "POST", body: JSON.stringify(body),
                       headers: {"Content-Type": "application/json", "X-Volgi-Token": TOKEN}})
      .then(function (r) { return r.json(); });
  }
  function option(select, value, text) {
    var o = document.createElement("option");
    o.value = value; o.textContent = text || value;
    select.appendChild(o);
  }
  function setRange(id, v) {
    var el = $(id);
    if (v === null || v === undefined) return;
    el.value = v;
    var out = $(id + "-out");
    if (out) out.textContent = id === "exposure" ? Math.pow(2, +el.value).toPrecision(3) : el.value;
  }
  function methodInfo() {
    var m = $("method").value;
    return S.options.methods.filter(function (x) { return x.name === m; })[0];
  }
  function showKnobs() {
    var info = methodInfo();
    document.querySelectorAll(".knob").forEach(function (k) {
      k.hidden = info.knobs.indexOf(k.getAttribute("data-knob")) < 0;
    });
    $("method-summary").textContent = info.summary + " (" + info.backends.join(", ") + ")";
  }
  function applyDefaults(d) {
    if (!d) return;
    S.options.knobs.forEach(function (k) { setRange(k, d[k]); });
    setRange("light-az", Math.round(d.light.azimuth)); setRange("light-el", Math.round(d.light.elevation));
    setRange("orbit-az", Math.round(d.orbit.azimuth)); setRange("orbit-el", Math.round(d.orbit.elevation));
    S.lightMoved = S.orbitMoved = false;
    drawPad();
  }

  function settings() {
    var s = {scene: $("scene").value, method: $("method").value, backend: $("backend").value,
             size: +$("size").value, light: null, orbit: null, exposure: null};
    // a scene whose defaults the page has not seen yet renders with its own knobs
    if (!S.needDefaults) methodInfo().knobs.forEach(function (k) { s[k] = +$(k).value; });
    if (S.lightMoved) s.light = {azimuth: +$("light-az").value, elevation: +$("light-el").value};
    if (S.orbitMoved) s.orbit = {azimuth: +$("orbit-az").value, elevation: +$("orbit-el").value};
    if (!$("auto-exposure").checked) s.exposure = Math.pow(2, +$("exposure").value);
    return s;
  }
  function send() {
    if (!S.session) return;
    var seq = ++S.seq;
    S.sent[seq] = performance.now();
    $("status").textContent = "rendering…";
    post("/api/render", {session: S.session, seq: seq, settings: settings()});
  }

  function showError(text) {
    var e = $("error");
    e.hidden = !text;
    e.textContent = text || "";
  }
  var BLANK = "data:image/gif;base64,R0lGODlhAQABAIAAAAAAAP///yH5BAEAAAAALAAAAAABAAEAAAIBRAA7";
  function setImage(img, url) {
    url = url || BLANK;
    if (img.getAttribute("src") === url) return Promise.resolve();
    img.src = url;
    return img.decode().catch(function () {});
  }
  function afterPaint() {
    return new Promise(function (res) { requestAnimationFrame(function () { requestAnimationFrame(res); }); });
  }
  function median(a) {
    var b = a.slice().sort(function (x, y) { return x - y; });
    return b.length ? b[Math.floor(b.length / 2)] : NaN;
  }
  function fmtMs(v) { return v === null || v === undefined ? "–" : v.toFixed(v < 10 ? 1 : 0) + " ms"; }

  function apply(v) {
    S.version = v.version;
    S.views++;
    showError(v.error);
    if (v.error) S.errors++;
    if (v.defaults && !v.error) S.lastDefaults = v.defaults;
    if (S.needDefaults && v.defaults && !v.error) { S.needDefaults = false; applyDefaults(v.defaults); }
    if ($("auto-exposure").checked && v.exposure) setRange("exposure", Math.log2(v.exposure).toFixed(1));
    // the server leaves out a truth image the page already shows (truth_kept)
    if (!v.truth_kept) S.truthId = v.truth_id || "";
    var truth = v.truth_kept ? $("truth").getAttribute("src") : v.truth;
    var done = Promise.all([setImage($("live"), v.live), setImage($("truth"), truth), setImage($("heat"), v.heat)]);
    return done.then(afterPaint).then(function () {
      var t0 = S.sent[v.seq];
      if (t0 !== undefined && v.seq === S.seq) {
        S.latencies.push(performance.now() - t0);
        Object.keys(S.sent).forEach(function (k) { if (+k <= v.seq) delete S.sent[k]; });
      }
      S.shownSeq = v.seq;
      S.lastView = {seq: v.seq, rel_l2: v.rel_l2, frame_ms: v.frame_ms, error: v.error, scene: v.scene,
                    method: v.method, spp: v.spp, orbit: v.orbit, light: v.light, truth_spp: v.truth_progress ? v.truth_progress.spp : null,
                    truth_done: v.truth_progress ? v.truth_progress.done : false, live: v.live};
      var lat = S.latencies.slice(-20);
      $("latency").textContent = lat.length ? "last " + fmtMs(lat[lat.length - 1]) + ", median of " +
        lat.length + " moves: " + fmtMs(median(lat)) : "–";
      $("frame-time").textContent = v.frame_ms ? "render " + fmtMs(v.frame_ms) + " on " + v.backend : "–";
      $("live-spp").textContent = v.spp ? "· " + v.spp + " spp so far" : "";
      var rel = $("rel-l2");
      rel.textContent = v.rel_l2 === null || v.rel_l2 === undefined ? "– (no truth yet)" : v.rel_l2.toPrecision(4);
      rel.setAttribute("data-value", v.rel_l2 === null || v.rel_l2 === undefined ? "" : String(v.rel_l2));
      var tp = v.truth_progress;
      if (tp) {
        $("truth-progress").value = tp.done ? 1 : Math.min(1, tp.spp / tp.target_spp);
        $("truth-text").textContent = tp.error ? tp.error : tp.spp + " spp" +
          (tp.noise ? ", noise floor (rel L2 of its std error) " + tp.noise.toPrecision(2) : "") +
          (tp.done ? " (done)" : " (of at most " + tp.target_spp + ", or " + tp.target_error + ")");
      }
      $("status").textContent = S.seq === v.seq ? "ready" : "rendering…";
      drawPareto(v);
    });
  }
  function poll() {
    fetch("/api/view?session=" + encodeURIComponent(S.session) + "&after=" + S.version +
          "&truth=" + encodeURIComponent(S.truthId || ""))
      .then(function (r) { return r.status === 200 ? r.json() : null; })
      .then(function (v) { return v ? apply(v) : null; })
      .catch(function (e) { $("status").textContent = "server unreachable: " + e; return new Promise(function (r) { setTimeout(r, 1000); }); })
      .then(poll);
  }

  function loadPareto() {
    if (!S.options.bench) { $("pareto-panel").hidden = true; return; }
    fetch("/api/pareto?scene=" + encodeURIComponent($("scene").value)).then(function (r) { return r.json(); })
      .then(function (d) { S.pareto = d; drawPareto(S.lastView || {}); });
  }
  function drawPareto(v) {
    if (!S.pareto) return;
    var cur = v.rel_l2 && v.frame_ms ? {time_ms: v.frame_ms, rel_l2: v.rel_l2, label: "this setting"} : null;
    VolgiPareto.draw($("pareto"), S.pareto.points, {current: cur, empty: "no points for this scene",
      onHover: function (p) { $("pareto-note").textContent = p.method + " " + p.backend + " " + p.settings +
        ": " + p.time_ms.toPrecision(3) + " ms, rel L2 " + p.rel_l2.toPrecision(3); }});
    if (!$("pareto-note").textContent)
      $("pareto-note").textContent = S.pareto.points.length + " points from " + S.pareto.folder +
        "; the ring is this setting (its time on this machine, at this size)";
  }

  function drawPad() {
    var c = $("light-pad"), g = c.getContext("2d");
    g.clearRect(0, 0, c.width, c.height);
    g.strokeStyle = "#ccc"; g.beginPath(); g.moveTo(0, c.height / 2); g.lineTo(c.width, c.height / 2); g.stroke();
    var x = (+$("light-az").value + 180) / 360 * c.width, y = (90 - +$("light-el").value) / 180 * c.height;
    g.fillStyle = "#f5b800"; g.beginPath(); g.arc(x, y, 6, 0, 2 * Math.PI); g.fill();
  }
  function dragger(el, onMove) {
    var down = false, last = null;
    el.addEventListener("pointerdown", function (e) { down = true; last = e; el.setPointerCapture(e.pointerId); onMove(e, null); });
    el.addEventListener("pointermove", function (e) { if (down) { onMove(e, last); last = e; } });
    el.addEventListener("pointerup", function () { down = false; });
  }

  function wire() {
    ["method", "backend", "size"].forEach(function (id) {
      $(id).addEventListener("change", function () { showKnobs(); send(); });
    });
    $("scene").addEventListener("change", function () {
      var sc = S.options.scenes[$("scene").value];
      if (sc && sc.defaults) applyDefaults(sc.defaults);
      else { S.needDefaults = true; S.lightMoved = S.orbitMoved = false; }
      loadPareto(); send();
    });
    $("open-scene").addEventListener("click", function () {
      var p = $("scene-path").value.trim();
      if (!p) return;
      if (!S.options.scenes[p]) { S.options.scenes[p] = {defaults: null}; option($("scene"), p); }
      $("scene").value = p; S.needDefaults = true; S.lightMoved = S.orbitMoved = false;
      loadPareto(); send();
    });
    S.options.knobs.forEach(function (k) {
      $(k).addEventListener("input", function () { setRange(k, $(k).value); send(); });
    });
    ["light-az", "light-el"].forEach(function (id) {
      $(id).addEventListener("input", function () { setRange(id, $(id).value); S.lightMoved = true; drawPad(); send(); });
    });
    ["orbit-az", "orbit-el"].forEach(function (id) {
      $(id).addEventListener("input", function () { setRange(id, $(id).value); S.orbitMoved = true; send(); });
    });
    $("exposure").addEventListener("input", function () {
      $("auto-exposure").checked = false; setRange("exposure", $("exposure").value); send();
    });
    $("auto-exposure").addEventListener("change", send);
    $("reset-view").addEventListener("click", function () {
      var sc = S.options.scenes[$("scene").value];
      applyDefaults(sc && sc.defaults || S.lastDefaults || null); send();
    });
    dragger($("light-pad"), function (e) {
      var c = $("light-pad"), r = c.getBoundingClientRect();
      setRange("light-az", Math.round((e.clientX - r.left) / r.width * 360 - 180));
      setRange("light-el", Math.round(90 - (e.clientY - r.top) / r.height * 180));
      S.lightMoved = true; drawPad(); send();
    });
    dragger($("live"), function (e, last) {
      if (!last) return;
      var az = +$("orbit-az").value - (e.clientX - last.clientX) * 0.5;
      az = ((az + 540) % 360) - 180;
      var el = Math.max(-89, Math.min(89, +$("orbit-el").value + (e.clientY - last.clientY) * 0.5));
      setRange("orbit-az", Math.round(az)); setRange("orbit-el", Math.round(el));
      S.orbitMoved = true; send();
    });
  }

  function init(opts) {
    S.options = opts;
    Object.keys(opts.scenes).forEach(function (n) { option($("scene"), n, n.split("/").pop()); });
    opts.methods.forEach(function (m) { option($("method"), m.name); });
    opts.backends.forEach(function (b) { option($("backend"), b); });
    opts.sizes.forEach(function (s) { option($("size"), s, s + " × " + s); });
    $("scene").value = opts.default_scene;
    $("backend").value = opts.default_backend;
    $("size").value = opts.default_size;
    var sc = opts.scenes[opts.default_scene];
    $("method").value = sc.defaults ? sc.defaults.method : opts.methods[0].name;
    applyDefaults(sc.defaults);
    $("colour-bar").src = opts.colour_bar;
    $("heat-scale").textContent = opts.heat_range[0] + " … " + opts.heat_range[1] + " of display white (log), as the contact sheets";
    showKnobs(); wire(); loadPareto();
    return post("/api/session", {}).then(function (r) { S.session = r.id; send(); poll(); });
  }
  fetch("/api/options").then(function (r) { return r.json(); }).then(init)
    .catch(function (e) { showError("volgi: error: the page could not start: " + e); });
})();
