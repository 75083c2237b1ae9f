// ev3bike replay: draws a logged ride of the LEGO EV3 bike (or any bicycle of a
// parameters file) in 3D, with charts, from the JSON inlined in this page.
// Written for ev3bike; no library. Canvas 2D with a painter's sort: a bike is a
// few hundred faces, and canvas 2D needs no GPU (headless browsers, old laptops).
//
// Frames: Meijaard et al. (2007): x forward, y right, z DOWN, origin at the rear
// contact point. A vertex of the upright bike moves, in this order, by its wheel's
// spin (about the hub, parallel to y), the steer (front frame and wheel, about
// the tilted steer axis), the kickstand swing (about its pivot, parallel to x),
// the lean (about the ground line x), the yaw psi (about z) and the position on
// the path.
"use strict";
(function () {
  var scriptStart = performance.now();
  var D = JSON.parse(document.getElementById("ride-data").textContent);
  var errorBox = document.getElementById("error");
  function fail(msg) {
    errorBox.hidden = false;
    errorBox.textContent = "replay error: " + msg;
    document.getElementById("status").setAttribute("data-error", String(msg));
  }
  window.addEventListener("error", function (e) { fail(e.message); });

  // ---- data ---------------------------------------------------------------
  function f32(b64) {
    var s = atob(b64), u = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
    return new Float32Array(u.buffer);
  }
  function decodeFrames(src) {
    var out = {};
    for (var k in src) out[k] = f32(src[k]);
    return out;
  }
  function decodeCharts(src) {
    var out = {};
    for (var k in src) out[k] = { t: f32(src[k].t), v: f32(src[k].v) };
    return out;
  }
  var F = decodeFrames(D.frames);
  var C = decodeCharts(D.charts);
  var O = D.overlay ? { frames: decodeFrames(D.overlay.frames), charts: decodeCharts(D.overlay.charts),
                        label: D.overlay.label, mode: D.overlay.mode } : null;
  var S = D.scene;
  var T0 = F.t[0], T1 = F.t[F.t.length - 1];
  if (O) T1 = Math.max(T1, O.frames.t[O.frames.t.length - 1]);

  var KEYS = ["theta", "delta", "x", "y", "psi", "rear_spin", "front_spin", "kick", "kick_up", "phase", "speed"];
  // state of a track at time t: linear between the two frames around t
  function sample(fr, t) {
    var ts = fr.t, n = ts.length, lo = 0, hi = n - 1;
    if (t <= ts[0]) hi = 0;
    else if (t >= ts[n - 1]) lo = hi = n - 1;
    else { while (hi - lo > 1) { var mid = (lo + hi) >> 1; if (ts[mid] <= t) lo = mid; else hi = mid; } }
    var a = lo === hi ? 0 : (t - ts[lo]) / (ts[hi] - ts[lo]), s = { t: t, i: lo };
    for (var k = 0; k < KEYS.length; k++) {
      var arr = fr[KEYS[k]];
      s[KEYS[k]] = arr[lo] + a * (arr[hi] - arr[lo]);
    }
    s.phase = fr.phase[a < 0.5 ? lo : hi];
    s.kick_up = fr.kick_up[a < 0.5 ? lo : hi];
    return s;
  }

  // ---- small vector algebra -------------------------------------------------
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function add(a, b) { return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]; }
  function scale(a, k) { return [a[0] * k, a[1] * k, a[2] * k]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
  function norm(a) { var l = Math.sqrt(dot(a, a)) || 1; return scale(a, 1 / l); }
  // Rodrigues: rotate v by angle about the unit axis k through point p
  function rotAbout(v, p, k, ang) {
    var d = sub(v, p), c = Math.cos(ang), s = Math.sin(ang);
    var r = add(add(scale(d, c), scale(cross(k, d), s)), scale(k, dot(k, d) * (1 - c)));
    return add(r, p);
  }
  var Y = [0, 1, 0], X = [1, 0, 0];

  // ---- the bike's pose ------------------------------------------------------
  var parts = S.parts.map(function (p) {
    var v = [];
    for (var i = 0; i < p.v.length; i += 3) v.push([p.v[i], p.v[i + 1], p.v[i + 2]]);
    return { g: p.g, n: p.n, c: hexRGB(p.c), v: v, f: p.f };
  });
  function hexRGB(h) { return [parseInt(h.substr(1, 2), 16), parseInt(h.substr(3, 2), 16), parseInt(h.substr(5, 2), 16)]; }

  // world coordinates of every part's vertices for state s, shifted sideways by dy
  function pose(s, dy) {
    var cl = Math.cos(s.theta), sl = Math.sin(s.theta), cp = Math.cos(s.psi), sp = Math.sin(s.psi);
    return parts.map(function (p) {
      var out = new Array(p.v.length);
      for (var i = 0; i < p.v.length; i++) {
        var v = p.v[i];
        // forward rolling turns the top of a wheel forward: a negative angle about +y (z is down)
        if (p.g === "rear_wheel") v = rotAbout(v, S.rearHub, Y, -s.rear_spin);
        if (p.g === "front_wheel") v = rotAbout(v, S.frontHub, Y, -s.front_spin);
        if (p.g === "front_frame" || p.g === "front_wheel") v = rotAbout(v, S.steerPoint, S.steerAxis, s.delta);
        if (p.g === "kickstand") v = rotAbout(v, S.kickPivot, X, s.kick);
        // lean about the ground line (x axis): positive to the right
        var y1 = v[1] * cl - v[2] * sl, z1 = v[1] * sl + v[2] * cl;
        // yaw about z (down): positive turns right
        out[i] = [s.x + v[0] * cp - y1 * sp, s.y + dy + v[0] * sp + y1 * cp, z1];
      }
      return out;
    });
  }

  // ---- camera ---------------------------------------------------------------
  // from the bike's left side, a little behind and above: the lean and the steer both show
  var cam = { az: -1.85, el: 0.3, dist: 1.7 * S.size, follow: true };
  var canvas = document.getElementById("view3d"), ctx = canvas.getContext("2d");
  var W = 0, H = 0, focal = 1, eye, basis, NEAR = 0.01 * S.size;
  function setCamera(target, heading) {
    var az = cam.az + (cam.follow ? heading : 0);
    eye = add(target, [cam.dist * Math.cos(cam.el) * Math.cos(az), cam.dist * Math.cos(cam.el) * Math.sin(az),
                       -cam.dist * Math.sin(cam.el)]);
    var f = norm(sub(target, eye)), r = norm(cross(f, [0, 0, -1])), u = cross(r, f);
    basis = { f: f, r: r, u: u };
    focal = 0.9 * Math.min(W, H * 1.4);
  }
  function toCam(p) { var d = sub(p, eye); return [dot(d, basis.r), dot(d, basis.u), dot(d, basis.f)]; }
  function proj(c) { return [W / 2 + focal * c[0] / c[2], H / 2 - focal * c[1] / c[2]]; }
  // keep the part of a polygon (camera coordinates) in front of the near plane
  function clipNear(poly) {
    var out = [];
    for (var i = 0; i < poly.length; i++) {
      var a = poly[i], b = poly[(i + 1) % poly.length], ina = a[2] > NEAR, inb = b[2] > NEAR;
      if (ina) out.push(a);
      if (ina !== inb) {
        var k = (NEAR - a[2]) / (b[2] - a[2]);
        out.push([a[0] + k * (b[0] - a[0]), a[1] + k * (b[1] - a[1]), NEAR]);
      }
    }
    return out;
  }
  function pathPoly(ctx2, poly) {
    var q = clipNear(poly);
    if (q.length < 2) return false;
    var p0 = proj(q[0]);
    ctx2.moveTo(p0[0], p0[1]);
    for (var i = 1; i < q.length; i++) { var p = proj(q[i]); ctx2.lineTo(p[0], p[1]); }
    return true;
  }
  function line3(a, b) {
    var ca = toCam(a), cb = toCam(b);
    if (ca[2] <= NEAR && cb[2] <= NEAR) return;
    if (ca[2] <= NEAR) { var k = (NEAR - ca[2]) / (cb[2] - ca[2]); ca = [ca[0] + k * (cb[0] - ca[0]), ca[1] + k * (cb[1] - ca[1]), NEAR]; }
    if (cb[2] <= NEAR) { var k2 = (NEAR - cb[2]) / (ca[2] - cb[2]); cb = [cb[0] + k2 * (ca[0] - cb[0]), cb[1] + k2 * (ca[1] - cb[1]), NEAR]; }
    var pa = proj(ca), pb = proj(cb);
    ctx.moveTo(pa[0], pa[1]); ctx.lineTo(pb[0], pb[1]);
  }

  var SKY = "#d6e6f5", GROUND = "#dfe7d2", GRID = "#c3cfb3", PATH = "#2463c9", GHOST = "#e8871e";
  var LIGHT = norm([-0.4, 0.5, -1.0]);
  var gridStep = Math.pow(10, Math.round(Math.log10(S.size / 3)));

  // path polyline, at most ~4000 points, for the ground
  function pathIndex(fr) {
    var n = fr.t.length, step = Math.max(1, Math.ceil(n / 4000)), idx = [];
    for (var i = 0; i < n; i += step) idx.push(i);
    if (idx[idx.length - 1] !== n - 1) idx.push(n - 1);
    return idx;
  }
  var pathIdx = pathIndex(F), pathIdxO = O ? pathIndex(O.frames) : null;
  // the fixed camera (&follow=0) looks at the middle of the whole path from far enough to see it
  var overview = (function () {
    var lo = [Infinity, Infinity], hi = [-Infinity, -Infinity];
    for (var i = 0; i < F.x.length; i++) {
      lo[0] = Math.min(lo[0], F.x[i]); hi[0] = Math.max(hi[0], F.x[i]);
      lo[1] = Math.min(lo[1], F.y[i]); hi[1] = Math.max(hi[1], F.y[i]);
    }
    var span = Math.max(hi[0] - lo[0], hi[1] - lo[1]) + S.size;
    return { target: [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, -0.18 * S.size], dist: 1.1 * span };
  })();
  // side by side: the second bike rides 1.2 bike lengths to the right; the camera backs off to see both
  var sideShift = O && O.mode === "side" ? 1.2 * S.size : 0;
  if (sideShift) cam.dist *= 1.3;

  function drawPath(fr, idx, tNow, color, dy, centre) {
    ctx.lineCap = "round";
    var reach = Math.max(40 * gridStep, 1.5 * cam.dist), cx = centre[0], cy = centre[1] - dy;
    for (var pass = 0; pass < 2; pass++) {
      ctx.beginPath();
      var started = false;
      for (var j = 1; j < idx.length; j++) {
        var a = idx[j - 1], b = idx[j];
        // far away it is a few pixels at most: not worth projecting
        if (Math.abs(fr.x[b] - cx) > reach || Math.abs(fr.y[b] - cy) > reach) continue;
        var done = fr.t[b] <= tNow;
        if ((pass === 1) !== done) continue;
        line3([fr.x[a], fr.y[a] + dy, 0], [fr.x[b], fr.y[b] + dy, 0]);
        started = true;
      }
      if (!started) continue;
      ctx.strokeStyle = color;
      ctx.globalAlpha = pass === 1 ? 0.95 : 0.25;
      ctx.lineWidth = pass === 1 ? 3 : 2;
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
  }

  function faceList(world, tint, alpha, list) {
    for (var pi = 0; pi < parts.length; pi++) {
      var p = parts[pi], wv = world[pi], cv = wv.map(toCam);
      for (var fi = 0; fi < p.f.length; fi++) {
        var f = p.f[fi], poly = [], depth = 0;
        for (var k = 0; k < f.length; k++) { poly.push(cv[f[k]]); depth += cv[f[k]][2]; }
        var a = wv[f[0]], b = wv[f[1]], c = wv[f[2]];
        var n = norm(cross(sub(b, a), sub(c, a)));
        if (dot(n, sub(eye, a)) < 0) n = scale(n, -1);
        var shade = 0.45 + 0.55 * Math.max(0, dot(n, LIGHT));
        var rgb = tint ? [0.4 * p.c[0] + 0.6 * tint[0], 0.4 * p.c[1] + 0.6 * tint[1], 0.4 * p.c[2] + 0.6 * tint[2]] : p.c;
        list.push({ d: depth / f.length, poly: poly, col: "rgb(" + Math.round(rgb[0] * shade) + "," +
          Math.round(rgb[1] * shade) + "," + Math.round(rgb[2] * shade) + ")", a: alpha });
      }
    }
  }
  function shadow(world) {
    ctx.beginPath();
    for (var pi = 0; pi < parts.length; pi++) {
      var p = parts[pi], wv = world[pi];
      for (var fi = 0; fi < p.f.length; fi++) {
        var f = p.f[fi];
        pathPoly(ctx, f.map(function (k) { return toCam([wv[k][0], wv[k][1], 0]); }));
        ctx.closePath();
      }
    }
    ctx.fillStyle = "rgba(40,50,30,0.18)";
    ctx.fill("nonzero");
  }

  var state = { t: T0, playing: false, rate: 1, last: null };
  function render() {
    var s = sample(F, state.t), so = O ? sample(O.frames, state.t) : null, soDrawn = so;
    if (so && O.mode === "ghost") {
      // overlaid: the second bike's lean, steer, wheels and kickstand on the first bike's
      // place on the ground, so the poses compare directly (its own path is drawn too)
      soDrawn = Object.assign({}, so, { x: s.x, y: s.y, psi: s.psi });
    }
    ctx.setTransform(ctxScale, 0, 0, ctxScale, 0, 0);
    ctx.fillStyle = SKY; ctx.fillRect(0, 0, W, H);
    // look at the middle of the wheelbase, a little above the ground (side by side:
    // between the two bikes, from far enough to see both wherever their paths went)
    var half = 0.5 * S.frontHub[0];
    var target = [s.x + half * Math.cos(s.psi), s.y + half * Math.sin(s.psi), -0.18 * S.size];
    var keepDist = cam.dist;
    if (so && O.mode === "side") {
      var ox = so.x + half * Math.cos(so.psi), oy = so.y + sideShift + half * Math.sin(so.psi);
      cam.dist = Math.max(cam.dist, 1.4 * Math.hypot(ox - target[0], oy - target[1]));
      target = [(target[0] + ox) / 2, (target[1] + oy) / 2, target[2]];
    }
    if (!cam.follow) target = overview.target;
    setCamera(target, cam.follow ? s.psi : 0);
    cam.dist = keepDist;
    // ground and its grid, around the bike
    var R = 60 * gridStep, gx = Math.round(s.x / gridStep) * gridStep, gy = Math.round(s.y / gridStep) * gridStep;
    ctx.beginPath();
    pathPoly(ctx, [[gx - R, gy - R, 0], [gx + R, gy - R, 0], [gx + R, gy + R, 0], [gx - R, gy + R, 0]].map(toCam));
    ctx.fillStyle = GROUND; ctx.fill();
    ctx.beginPath();
    var G = 20 * gridStep;
    for (var k = -20; k <= 20; k++) {
      line3([gx + k * gridStep, gy - G, 0], [gx + k * gridStep, gy + G, 0]);
      line3([gx - G, gy + k * gridStep, 0], [gx + G, gy + k * gridStep, 0]);
    }
    ctx.strokeStyle = GRID; ctx.lineWidth = 1; ctx.stroke();
    drawPath(F, pathIdx, state.t, PATH, 0, target);
    if (O) drawPath(O.frames, pathIdxO, state.t, GHOST, sideShift, target);
    var world = pose(s, 0), worldO = O ? pose(soDrawn, O.mode === "side" ? sideShift : 0) : null;
    shadow(world);
    if (worldO) shadow(worldO);
    // side by side the two bikes share one depth order; overlaid, the second is a
    // translucent skin drawn over the first, so it shows where the poses differ and tints where they agree
    var layers = [[]];
    faceList(world, null, 1, layers[0]);
    if (worldO) {
      if (O.mode === "side") faceList(worldO, [232, 135, 30], 1, layers[0]);
      else { layers.push([]); faceList(worldO, [232, 135, 30], 0.42, layers[1]); }
    }
    ctx.lineJoin = "round";
    layers.forEach(function (faces) {
      faces.sort(function (p, q) { return q.d - p.d; });
      for (var i = 0; i < faces.length; i++) {
        var fc = faces[i];
        ctx.beginPath();
        if (!pathPoly(ctx, fc.poly)) continue;
        ctx.closePath();
        ctx.globalAlpha = fc.a;
        ctx.fillStyle = fc.col; ctx.fill();
        ctx.strokeStyle = fc.col; ctx.lineWidth = 0.6; ctx.stroke();
      }
    });
    ctx.globalAlpha = 1;
    hud(s, so);
    drawCharts(state.t);
    controls(s);
  }

  // ---- text -----------------------------------------------------------------
  function deg(r) { return (r * 180 / Math.PI).toFixed(1) + "\u00b0"; }
  function phaseName(i) { i = Math.round(i); return i >= 0 && i < D.phaseNames.length ? D.phaseNames[i] : "other"; }
  var hudBox = document.getElementById("hud");
  function hud(s, so) {
    // the heading wrapped to -180..180 deg (a bike that turned a full circle heads 0 again)
    var heading = ((s.psi * 180 / Math.PI) % 360 + 540) % 360 - 180, lines = [
      "lean " + deg(s.theta) + " &nbsp; steer " + deg(s.delta) + " &nbsp; speed " + s.speed.toFixed(2) + " m/s",
      "path: " + s.x.toFixed(2) + " m ahead, " + Math.abs(s.y).toFixed(2) + " m " + (s.y >= 0 ? "right" : "left") +
        ", heading " + heading.toFixed(1) + "\u00b0",
      "kickstand " + (s.kick_up > 0.5 ? "up" : "down") + " (" + deg(s.kick) + ")"];
    if (so) lines.push("<span style='color:" + GHOST + "'>" + esc(O.label) + ": " +
                       (O.charts.lean ? "lean " + deg(so.theta) + ", " : "") + "steer " + deg(so.delta) + "</span>");
    if (state.t >= T1 - 1e-6) lines.push("<b>ended: " + esc(D.stopReason) + "</b>");
    hudBox.innerHTML = lines.join("<br>");
  }
  function esc(x) { return String(x).replace(/[&<>"]/g, function (c) { return "&#" + c.charCodeAt(0) + ";"; }); }

  document.getElementById("title").textContent = D.title;
  document.getElementById("info").textContent = "bike: " + D.params + " \u00b7 " + D.rows + " ticks, " +
    D.duration.toFixed(2) + " s" + (D.framesShown < D.rows ? " \u00b7 " + D.framesShown + " frames drawn" : "");
  document.getElementById("reason").textContent = "stop reason: " + D.stopReason;
  document.getElementById("legend").innerHTML = "<span style='color:" + PATH + "'>\u2501</span> path (yaw rate (V\u03b4 + c\u03b4\u0307) cos\u03bb / w)" +
    (O ? " &nbsp; <span style='color:" + GHOST + "'>\u25a0 " + esc(O.label) + (O.mode === "side" ? " (beside)" : " (overlaid)") + "</span>" : "") +
    " &nbsp; drag: turn \u00b7 wheel: zoom";

  // ---- charts ---------------------------------------------------------------
  var PHASE_COLORS = { calibrate: "rgba(142,107,191,0.13)", run: "rgba(47,143,78,0.10)", stop: "rgba(194,54,43,0.12)" };
  var PHASE_SOLID = { calibrate: "#8e6bbf", run: "#2f8f4e", stop: "#c2362b" };
  var charts = [
    { id: "c-lean", title: "lean \u03b8 (deg)", series: [["lean", "#1f2328"]] },
    { id: "c-steer", title: "steer \u03b4 (deg)", series: [["steer", "#1f2328"]] },
    { id: "c-duty", title: "duty (%): steer (blue), drive (grey)", series: [["steer_pct", "#2463c9"], ["drive_pct", "#7a7f87"]],
      fixed: [-100, 100] },
    { id: "c-phase", title: "phase; speed (m/s)", series: [["speed", "#1f2328"]], phases: true },
  ].map(function (c) { c.canvas = document.getElementById(c.id); c.ctx = c.canvas.getContext("2d"); return c; });
  var map = { canvas: document.getElementById("c-map") };
  map.ctx = map.canvas.getContext("2d");
  var PAD = { l: 44, r: 8, t: 16, b: 14 };
  function tx(c, t) { return PAD.l + (t - T0) / Math.max(T1 - T0, 1e-9) * (c.w - PAD.l - PAD.r); }
  function range(list) {
    var lo = Infinity, hi = -Infinity;
    list.forEach(function (a) { for (var i = 0; i < a.length; i++) { if (a[i] < lo) lo = a[i]; if (a[i] > hi) hi = a[i]; } });
    if (!isFinite(lo)) { lo = -1; hi = 1; }
    if (hi - lo < 1e-6) { lo -= 1; hi += 1; }
    var m = 0.08 * (hi - lo);
    return [lo - m, hi + m];
  }
  function drawSeries(g, c, ser, color, lo, hi, dashed) {
    g.beginPath();
    for (var i = 0; i < ser.t.length; i++) {
      var x = tx(c, ser.t[i]), y = PAD.t + (hi - ser.v[i]) / (hi - lo) * (c.h - PAD.t - PAD.b);
      if (i === 0) g.moveTo(x, y); else g.lineTo(x, y);
    }
    g.setLineDash(dashed ? [5, 3] : []);
    g.strokeStyle = color; g.lineWidth = dashed ? 1.6 : 1.2; g.stroke();
    g.setLineDash([]);
  }
  function roundStep(raw) {
    var p = Math.pow(10, Math.floor(Math.log10(raw))), m = raw / p;
    return (m <= 1 ? 1 : m <= 2 ? 2 : m <= 5 ? 5 : 10) * p;
  }
  function prepareChart(c) {
    var dpr = window.devicePixelRatio || 1;
    c.w = c.canvas.clientWidth; c.h = c.canvas.clientHeight;
    c.canvas.width = Math.max(1, Math.round(c.w * dpr)); c.canvas.height = Math.max(1, Math.round(c.h * dpr));
    var off = document.createElement("canvas");
    off.width = c.canvas.width; off.height = c.canvas.height;
    var g = off.getContext("2d");
    g.scale(dpr, dpr);
    g.fillStyle = "#fff"; g.fillRect(0, 0, c.w, c.h);
    D.phases.forEach(function (ph) {
      g.fillStyle = c.phases ? PHASE_SOLID[ph[2]] || "#999" : PHASE_COLORS[ph[2]] || "rgba(0,0,0,0.05)";
      var x0 = tx(c, ph[0]), x1 = tx(c, ph[1]);
      if (c.phases) g.fillRect(x0, c.h - PAD.b - 8, Math.max(1, x1 - x0), 8);
      else g.fillRect(x0, PAD.t, Math.max(1, x1 - x0), c.h - PAD.t - PAD.b);
    });
    var arrays = [];
    c.series.forEach(function (sr) { arrays.push(C[sr[0]].v); if (O && O.charts[sr[0]] && sr[0] !== "speed") arrays.push(O.charts[sr[0]].v); });
    var r = c.fixed || range(arrays), lo = r[0], hi = r[1];
    g.strokeStyle = "#d5d9de"; g.fillStyle = "#57606a"; g.font = "10px system-ui, sans-serif"; g.lineWidth = 1;
    // grid lines at round values: a step of 1, 2 or 5 times a power of ten, three to six of them
    var yStep = roundStep((hi - lo) / 4), digits = Math.max(0, -Math.floor(Math.log10(yStep) + 1e-9));
    for (var v = Math.ceil(lo / yStep - 1e-9) * yStep; v <= hi + 1e-9 * yStep; v += yStep) {
      var y = PAD.t + (hi - v) / (hi - lo) * (c.h - PAD.t - PAD.b);
      g.beginPath(); g.moveTo(PAD.l, y); g.lineTo(c.w - PAD.r, y); g.stroke();
      g.fillText((Math.abs(v) < yStep * 1e-6 ? 0 : v).toFixed(digits), 2, Math.min(Math.max(y + 3, PAD.t + 7), c.h - PAD.b));
    }
    if (lo < 0 && hi > 0) {
      var y0 = PAD.t + hi / (hi - lo) * (c.h - PAD.t - PAD.b);
      g.strokeStyle = "#9aa1a9"; g.beginPath(); g.moveTo(PAD.l, y0); g.lineTo(c.w - PAD.r, y0); g.stroke();
    }
    c.series.forEach(function (sr) {
      drawSeries(g, c, C[sr[0]], sr[1], lo, hi, false);
      if (O && O.charts[sr[0]] && (sr[0] === "lean" || sr[0] === "steer")) drawSeries(g, c, O.charts[sr[0]], GHOST, lo, hi, true);
    });
    g.fillStyle = "#1f2328"; g.font = "11px system-ui, sans-serif";
    g.fillText(c.title, PAD.l + 4, 11);
    // time ticks (s from the start) along every chart's foot, labelled on the last
    var span = Math.max(T1 - T0, 1e-9), steps = [0.1, 0.2, 0.5, 1, 2, 5, 10, 15, 30, 60, 120, 300, 600, 1200], step = steps[steps.length - 1];
    for (var si = 0; si < steps.length; si++) if (span / steps[si] <= 10) { step = steps[si]; break; }
    g.fillStyle = "#57606a"; g.strokeStyle = "#9aa1a9";
    for (var ts = 0; ts <= span + 1e-9; ts += step) {
      var xt = tx(c, T0 + ts);
      g.beginPath(); g.moveTo(xt, c.h - PAD.b); g.lineTo(xt, c.h - PAD.b + 3); g.stroke();
      if (c.phases) g.fillText(String(Math.round(ts * 10) / 10) + (ts === 0 ? " s" : ""), xt - 3, c.h - 2);
    }
    if (c.phases) {
      var x = PAD.l + 130;
      D.phaseNames.forEach(function (n) { g.fillStyle = PHASE_SOLID[n]; g.fillRect(x, 3, 9, 9); g.fillStyle = "#1f2328"; g.fillText(n, x + 12, 11); x += 70; });
    }
    c.off = off; c.dpr = dpr;
  }
  function prepareMap() {
    var c = map, dpr = window.devicePixelRatio || 1;
    c.w = c.canvas.clientWidth; c.h = c.canvas.clientHeight;
    c.canvas.width = Math.max(1, Math.round(c.w * dpr)); c.canvas.height = Math.max(1, Math.round(c.h * dpr));
    c.dpr = dpr;
    var xs = [F.x], ys = [F.y];
    if (O) { xs.push(O.frames.x); ys.push(O.frames.y.map(function (v) { return v + sideShift; })); }
    var rx = range(xs), ry = range(ys);
    // the same scale on both axes: a straight run looks straight, a drift looks as big as it is
    var sc = Math.min((c.w - 20) / (rx[1] - rx[0]), (c.h - 30) / Math.max(ry[1] - ry[0], 0.2 * S.size));
    c.sc = sc; c.cx = (rx[0] + rx[1]) / 2; c.cy = (ry[0] + ry[1]) / 2;
    c.off = null;
  }
  function mapXY(x, y) { return [map.w / 2 + (x - map.cx) * map.sc, 8 + (map.h - 8) / 2 + (y - map.cy) * map.sc]; }
  function drawMap(s, so) {
    var g = map.ctx;
    if (!map.off) {
      map.off = document.createElement("canvas");
      map.off.width = map.canvas.width; map.off.height = map.canvas.height;
      map.ctx = map.off.getContext("2d");
      drawMapStatic();
      map.ctx = g;
    }
    g.setTransform(1, 0, 0, 1, 0, 0);
    g.drawImage(map.off, 0, 0);
    g.setTransform(map.dpr, 0, 0, map.dpr, 0, 0);
    function dotAt(st, dy, color) {
      var p = mapXY(st.x, st.y + dy);
      g.beginPath(); g.arc(p[0], p[1], 4, 0, 2 * Math.PI); g.fillStyle = color; g.fill();
      g.beginPath(); g.moveTo(p[0], p[1]); g.lineTo(p[0] + 12 * Math.cos(st.psi), p[1] + 12 * Math.sin(st.psi));
      g.strokeStyle = color; g.lineWidth = 2; g.stroke();
    }
    dotAt(s, 0, PATH);
    if (so) dotAt(so, sideShift, GHOST);
  }
  function drawMapStatic() {
    var g = map.ctx;
    g.setTransform(map.dpr, 0, 0, map.dpr, 0, 0);
    g.fillStyle = "#fff"; g.fillRect(0, 0, map.w, map.h);
    g.fillStyle = "#1f2328"; g.font = "11px system-ui, sans-serif";
    g.fillText("path seen from above (x forward \u2192, y right \u2193, equal scale)", 6, 12);
    function trace(fr, idx, dy, color) {
      g.beginPath();
      for (var j = 0; j < idx.length; j++) { var p = mapXY(fr.x[idx[j]], fr.y[idx[j]] + dy); if (j) g.lineTo(p[0], p[1]); else g.moveTo(p[0], p[1]); }
      g.strokeStyle = color; g.lineWidth = 1.6; g.stroke();
    }
    trace(F, pathIdx, 0, PATH);
    if (O) trace(O.frames, pathIdxO, sideShift, GHOST);
    var ex = F.x[F.x.length - 1], ey = F.y[F.y.length - 1];
    g.fillStyle = "#57606a";
    g.fillText("ends " + ex.toFixed(2) + " m ahead and " + Math.abs(ey).toFixed(2) + " m " + (ey >= 0 ? "right" : "left") +
               " of where it started", 6, map.h - 4);
  }
  function drawCharts(t) {
    charts.forEach(function (c) {
      var g = c.ctx;
      g.setTransform(1, 0, 0, 1, 0, 0);
      g.drawImage(c.off, 0, 0);
      g.setTransform(c.dpr, 0, 0, c.dpr, 0, 0);
      var x = tx(c, t);
      g.strokeStyle = "#c2362b"; g.lineWidth = 1.5;
      g.beginPath(); g.moveTo(x, PAD.t - 4); g.lineTo(x, c.h - PAD.b + 2); g.stroke();
    });
    var s = sample(F, t);
    drawMap(s, O ? sample(O.frames, t) : null);
  }

  // ---- controls -------------------------------------------------------------
  var playBtn = document.getElementById("play"), scrub = document.getElementById("scrub");
  var clock = document.getElementById("clock"), phaseBadge = document.getElementById("phase");
  var rateSel = document.getElementById("rate"), status = document.getElementById("status");
  function controls(s) {
    var ph = phaseName(s.phase);
    clock.textContent = (state.t - T0).toFixed(2) + " / " + (T1 - T0).toFixed(2) + " s";
    phaseBadge.textContent = ph;
    phaseBadge.className = "badge " + ph;
    playBtn.innerHTML = state.playing ? "&#10074;&#10074;" : "&#9654;";
    if (!scrubbing) scrub.value = String(Math.round(1000 * (state.t - T0) / Math.max(T1 - T0, 1e-9)));
    status.textContent = "t=" + state.t.toFixed(3) + " phase=" + ph;
    status.setAttribute("data-t", state.t.toFixed(3));
    status.setAttribute("data-phase", ph);
    status.setAttribute("data-kick", s.kick_up > 0.5 ? "up" : "down");
    status.setAttribute("data-x", s.x.toFixed(4));
    status.setAttribute("data-y", s.y.toFixed(4));
    status.setAttribute("data-reason", D.stopReason);
  }
  var scrubbing = false;
  function seek(t) { state.t = Math.min(T1, Math.max(T0, t)); render(); }
  function setPlaying(on) {
    if (on && state.t >= T1 - 1e-9) state.t = T0;
    state.playing = on; state.last = null;
    if (on) requestAnimationFrame(tick);
    render();
  }
  function tick(now) {
    if (!state.playing) return;
    if (state.last !== null) state.t += (now - state.last) / 1000 * state.rate;
    state.last = now;
    if (state.t >= T1) { state.t = T1; state.playing = false; }
    render();
    if (state.playing) requestAnimationFrame(tick);
  }
  playBtn.addEventListener("click", function () { setPlaying(!state.playing); });
  scrub.addEventListener("input", function () { scrubbing = true; seek(T0 + scrub.value / 1000 * (T1 - T0)); scrubbing = false; });
  rateSel.addEventListener("change", function () { state.rate = parseFloat(rateSel.value); });
  window.addEventListener("keydown", function (e) {
    if (e.target && e.target.tagName === "SELECT") return;
    if (e.key === " ") { e.preventDefault(); setPlaying(!state.playing); }
    else if (e.key === "ArrowRight") seek(state.t + 0.1 * state.rate);
    else if (e.key === "ArrowLeft") seek(state.t - 0.1 * state.rate);
    else if (e.key === "Home") seek(T0);
    else if (e.key === "End") seek(T1);
  });
  charts.forEach(function (c) {
    function at(e) { var r = c.canvas.getBoundingClientRect(); seek(T0 + (e.clientX - r.left - PAD.l) / (c.w - PAD.l - PAD.r) * (T1 - T0)); }
    c.canvas.addEventListener("mousedown", function (e) { at(e); c.drag = true; });
    window.addEventListener("mousemove", function (e) { if (c.drag) at(e); });
    window.addEventListener("mouseup", function () { c.drag = false; });
  });
  var drag = null;
  canvas.addEventListener("mousedown", function (e) { drag = [e.clientX, e.clientY, cam.az, cam.el]; });
  window.addEventListener("mouseup", function () { drag = null; });
  window.addEventListener("mousemove", function (e) {
    if (!drag) return;
    cam.az = drag[2] - (e.clientX - drag[0]) * 0.008;
    cam.el = Math.min(1.5, Math.max(0.03, drag[3] + (e.clientY - drag[1]) * 0.006));
    render();
  });
  canvas.addEventListener("wheel", function (e) {
    e.preventDefault();
    cam.dist = Math.min(40 * S.size, Math.max(0.4 * S.size, cam.dist * Math.exp(e.deltaY * 0.001)));
    render();
  }, { passive: false });

  function resize() {
    var dpr = window.devicePixelRatio || 1;
    W = canvas.clientWidth; H = canvas.clientHeight;
    canvas.width = Math.max(1, Math.round(W * dpr)); canvas.height = Math.max(1, Math.round(H * dpr));
    ctx = canvas.getContext("2d");
    charts.forEach(prepareChart);
    prepareMap();
    ctxScale = dpr;
  }
  var ctxScale = 1;
  window.addEventListener("resize", function () { resize(); render(); });

  // #t=4.5 (seconds from the start) seeks there, paused; add &play to play from there,
  // &rate=2 for the speed, &az=..&el=.. (rad, camera about the bike's heading), &dist=.. (m),
  // &follow=0 for a camera that stays put and watches the whole path.
  function fromHash() {
    var q = {};
    (location.hash.slice(1) + "&" + location.search.slice(1)).split("&").forEach(function (kv) {
      if (!kv) return;
      var i = kv.indexOf("=");
      q[i < 0 ? kv : kv.slice(0, i)] = i < 0 ? "" : decodeURIComponent(kv.slice(i + 1));
    });
    return q;
  }
  resize();
  var q = fromHash();
  if (q.rate) { state.rate = parseFloat(q.rate) || 1; rateSel.value = q.rate; }
  // &clean: the 3D view without the text boxes on it (figures for a report)
  if (q.clean !== undefined) { hudBox.style.display = "none"; document.getElementById("legend").style.display = "none"; }
  if (q.az) cam.az = parseFloat(q.az);
  if (q.el) cam.el = parseFloat(q.el);
  if (q.follow === "0") { cam.follow = false; cam.dist = Math.max(cam.dist, overview.dist); }
  if (q.dist) cam.dist = parseFloat(q.dist);
  state.t = q.t !== undefined ? Math.min(T1, Math.max(T0, T0 + parseFloat(q.t))) : T0;
  render();
  // opened plainly, it plays; with #t=... it waits there (screenshots, links to a moment)
  if (q.play !== undefined || q.t === undefined) setPlaying(true);
  window.addEventListener("hashchange", function () { var h = fromHash(); if (h.t !== undefined) seek(T0 + parseFloat(h.t)); });
  // &bench=N: draw N frames spread over the ride and report the mean cost per frame
  // (ms, in data-frame-ms) and the time from the script's start to the first frame
  status.setAttribute("data-startup-ms", (performance.now() - scriptStart).toFixed(1));
  if (q.bench) {
    var nb = parseInt(q.bench, 10) || 100, t0b = performance.now();
    state.playing = false;
    for (var b = 0; b < nb; b++) { state.t = T0 + (T1 - T0) * b / nb; render(); }
    status.setAttribute("data-frame-ms", ((performance.now() - t0b) / nb).toFixed(2));
  }
  status.setAttribute("data-ready", "1");
})();
