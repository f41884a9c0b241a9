"use strict";
(function () {
  const D = JSON.parse(document.getElementById("duavnet-data").textContent);
  const ESC = { "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" };
  function esc(v) { return String(v).replace(/[&<>"']/g, (c) => ESC[c]); }
  function dec(b64, Type) {
    const s = atob(b64), u = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
    return new Type(u.buffer);
  }
  // D.m: dUAVs plus intruders (only with several intruders; else the one mUAV)
  const M = D.m || D.n + 1, F = D.frames;
  const target = D.intruder ? dec(D.intruder, Int16Array) : null;  // a CH's intruder or -1
  const ticks = dec(D.ticks, Float64Array), pos = dec(D.pos, Uint16Array);
  const role = dec(D.role, Uint8Array), cluster = dec(D.cluster, Int16Array);
  const parent = dec(D.parent, Int16Array), dispPhase = dec(D.dispPhase, Uint8Array);
  const head = dec(D.head, Int16Array), headSize = dec(D.headSize, Uint16Array);
  const nClusters = dec(D.nClusters, Uint16Array);
  const ROLE = { UAV: 1, DUAV: 2, CH: 3, DEAD: 4, MUAV: 5 };
  const BG = [244, 245, 247], TRAIL = 500;
  const PALETTE = ["#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
    "#bcbd22", "#ff7f0e", "#7f7f7f", "#393b79", "#637939", "#8c6d31"];
  const canvas = document.getElementById("c"), ctx = canvas.getContext("2d");
  const view = document.getElementById("view"), hud = document.getElementById("hud");
  const slider = document.getElementById("slider"), tickEl = document.getElementById("tick");
  const playBtn = document.getElementById("play"), speedSel = document.getElementById("speed");
  const evEl = document.getElementById("events");
  const byCluster = document.getElementById("byCluster");
  const follow = document.getElementById("follow"), shadows = document.getElementById("shadows");
  const Z = D.zone, centre = [Z[0] / 2, Z[1] / 2, Z[2] / 2];
  const big = Math.max(Z[0], Z[1], Z[2]);
  const cam = { yaw: -0.95, pitch: 0.38, dist: 2.3 * big, fov: 45 * Math.PI / 180,
    target: centre.slice() };
  function fitDist() {  // whole zone box (its bounding sphere) in view
    const r = 0.5 * Math.hypot(Z[0], Z[1], Z[2]);
    const half = Math.min(cam.fov / 2, Math.atan(Math.tan(cam.fov / 2) * W / H));
    return 1.02 * r / Math.sin(half);
  }
  let frame = 0, playing = false, simTick = ticks[0], lastT = null, dirty = true;
  let W = 1, H = 1, dpr = 1;

  function P(f, i) {  // position of UAV i in frame f, or null if absent
    const o = (f * M + i) * 3;
    if (pos[o] === 65535) return null;
    return [D.lo[0] + pos[o] * D.scale[0], D.lo[1] + pos[o + 1] * D.scale[1],
      D.lo[2] + pos[o + 2] * D.scale[2]];
  }
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function cross(a, b) {
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  }
  function norm(a) { const l = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / l, a[1] / l,
    a[2] / l]; }
  let eye, right, up, fwd, focal;
  function setupCamera() {
    const cp = Math.cos(cam.pitch);
    const dir = [cp * Math.cos(cam.yaw), cp * Math.sin(cam.yaw), Math.sin(cam.pitch)];
    eye = [cam.target[0] + cam.dist * dir[0], cam.target[1] + cam.dist * dir[1],
      cam.target[2] + cam.dist * dir[2]];
    fwd = norm(sub(cam.target, eye));
    right = norm(cross(fwd, [0, 0, 1]));
    up = cross(right, fwd);
    focal = (H / 2) / Math.tan(cam.fov / 2);
  }
  function project(p) {  // -> [sx, sy, depth] or null behind the camera
    const d = sub(p, eye), z = dot(d, fwd);
    if (z < 1) return null;
    return [W / 2 + focal * dot(d, right) / z, H / 2 - focal * dot(d, up) / z, z];
  }
  function line(a, b, color, width, dash) {
    const pa = project(a), pb = project(b);
    if (!pa || !pb) return;
    ctx.strokeStyle = color; ctx.lineWidth = width;
    ctx.setLineDash(dash || []);
    ctx.beginPath(); ctx.moveTo(pa[0], pa[1]); ctx.lineTo(pb[0], pb[1]); ctx.stroke();
    ctx.setLineDash([]);
  }
  function drawZone() {
    const [a, b, c] = Z;
    const g = 5;
    for (let i = 1; i < g; i++) {
      line([a * i / g, 0, 0], [a * i / g, b, 0], "#e2e4e8", 1);
      line([0, b * i / g, 0], [a, b * i / g, 0], "#e2e4e8", 1);
    }
    const v = [[0, 0, 0], [a, 0, 0], [a, b, 0], [0, b, 0], [0, 0, c], [a, 0, c], [a, b, c],
      [0, b, c]];
    const e = [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4], [0, 4], [1, 5],
      [2, 6], [3, 7]];
    for (const [i, j] of e) line(v[i], v[j], "#8a8f99", 1.2);
    ctx.fillStyle = "#8a8f99"; ctx.font = "12px system-ui, sans-serif";
    const lab = [["x (u)", [a * 1.1, 0, 0]], ["y (u)", [0, b * 1.1, 0]],
      ["z (u)", [0, 0, c * 1.06]]];
    for (const [t, p] of lab) { const q = project(p); if (q) ctx.fillText(t, q[0], q[1]); }
    drawScale(a, b, c, g);
  }
  let scaleLabels = [];
  function drawScale(a, b, c, g) {  // tick marks and values (u) along the three edges at 0
    const out = [], off = 0.03 * Math.max(a, b, c);
    ctx.fillStyle = "#4a4f59"; ctx.font = "11px system-ui, sans-serif";
    ctx.textAlign = "center"; ctx.textBaseline = "middle";
    for (let i = 0; i <= g; i++) {
      const x = a * i / g, y = b * i / g, z = c * i / g;
      for (const [k, at, out1] of [[0, [x, 0, 0], [x, -off, 0]], [1, [0, y, 0], [-off, y, 0]],
        [2, [0, 0, z], [-off, -off, z]]]) {
        if (i === 0 && k !== 0) continue;  // the origin is labelled once
        line(at, out1, "#8a8f99", 1);
        const q = project([2 * out1[0] - at[0], 2 * out1[1] - at[1], out1[2]]);
        if (!q) continue;
        const text = String(Math.round([a, b, c][k] * i / g * 10) / 10);
        ctx.fillText(text, q[0], q[1]);
        out.push({ axis: "xyz"[k], text: text, x: q[0], y: q[1] });
      }
    }
    ctx.textAlign = "start"; ctx.textBaseline = "alphabetic";
    scaleLabels = out;
  }
  function plain(v) {  // an event detail value in words: no JSON quotes or braces
    if (v === null || v === undefined) return "-";
    if (typeof v === "number") return String(Math.round(v * 100) / 100);
    if (Array.isArray(v)) return v.length ? "[" + v.map(plain).join(", ") + "]" : "none";
    if (typeof v === "object") return Object.keys(v).length ? "(" + Object.keys(v).map((k) =>
      k + " " + plain(v[k])).join(", ") + ")" : "none";
    return String(v);
  }
  function detailText(s) {  // '{"phase": "chase", "from": "x"}' -> 'phase chase, from x'
    if (!s || s === "{}" || s === "null") return "";
    let o;
    try { o = JSON.parse(s); } catch (err) { return String(s); }
    if (o === null || typeof o !== "object" || Array.isArray(o)) return plain(o);
    return Object.keys(o).filter((k) => k !== "node").map((k) => k + " " + plain(o[k]))
      .join(", ");
  }
  function colourOf(f, i, r) {
    if (r === ROLE.MUAV) return "#e02020";
    if (r === ROLE.DEAD) return "#b4b4b4";
    if (r === ROLE.CH) return "#111111";
    if (r === ROLE.UAV) return "#ffffff";
    if (byCluster.checked) {
      const c = cluster[f * M + i];
      return c >= 0 ? PALETTE[c % PALETTE.length] : "#2f6fd6";
    }
    return "#2f6fd6";
  }
  function draw() {
    dirty = false;
    const f = frame;
    if (follow.checked) { const m = P(f, D.n); if (m) cam.target = m; }
    else cam.target = centre.slice();
    setupCamera();
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = "rgb(" + BG.join(",") + ")";
    ctx.fillRect(0, 0, W, H);
    drawZone();
    const pts = [];
    for (let i = 0; i < M; i++) {
      const r = role[f * M + i];
      if (!r) continue;
      const p = P(f, i);
      if (p) pts.push([i, r, p]);
    }
    if (shadows.checked) {
      ctx.fillStyle = "rgba(0,0,0,0.10)";
      for (const [, , p] of pts) {
        const q = project([p[0], p[1], 0]);
        if (q) { ctx.beginPath(); ctx.arc(q[0], q[1], Math.max(1.5, focal * 6 / q[2]), 0,
          2 * Math.PI); ctx.fill(); }
      }
    }
    // trail of every intruder over the last TRAIL ticks, thinned to at most 300 points
    const g0 = frameOf(ticks[f] - TRAIL), step = Math.max(1, Math.floor((f - g0) / 300));
    for (let u = D.n; u < M; u++) {
      let prev = null;
      for (let g = g0; g <= f; g += step) {
        const p = P(g, u);
        if (p && prev) line(prev, p, "rgba(224,32,32,0.35)", 1.2);
        if (p) prev = p;
      }
      const cur = P(f, u);
      if (prev && cur) line(prev, cur, "rgba(224,32,32,0.35)", 1.2);
    }
    // several intruders: a dashed line from every leading CH to the intruder it chases
    if (target) for (const [i, r, p] of pts) {
      const j = r === ROLE.CH ? target[f * M + i] : -1;
      const q = j >= 0 ? P(f, D.n + j) : null;
      if (q) line(p, q, PALETTE[i % PALETTE.length], 1.4, [6, 4]);
    }
    // branch links child -> parent
    for (const [i, r, p] of pts) {
      if (r === ROLE.DEAD || r === ROLE.MUAV) continue;
      const pa = parent[f * M + i];
      if (pa < 0 || pa >= M) continue;
      const q = P(f, pa);
      if (!q || !role[f * M + pa]) continue;
      const col = byCluster.checked && cluster[f * M + i] >= 0 ?
        PALETTE[cluster[f * M + i] % PALETTE.length] : "#4a5568";
      line(p, q, col, 1.6);
    }
    // nodes, far to near
    const proj = [];
    for (const [i, r, p] of pts) { const q = project(p); if (q) proj.push([q, i, r]); }
    proj.sort((a, b) => b[0][2] - a[0][2]);
    for (const [q, i, r] of proj) {
      const world = r === ROLE.MUAV ? 1.6 * D.bodyRadius : (r === ROLE.CH ? 1.25 : 1.0) *
        D.bodyRadius;
      const rad = Math.max(r === ROLE.MUAV ? 4 : 2.5, focal * world / q[2]);
      ctx.beginPath(); ctx.arc(q[0], q[1], rad, 0, 2 * Math.PI);
      ctx.fillStyle = colourOf(f, i, r); ctx.fill();
      if (r === ROLE.MUAV && M > D.n + 1) {  // several intruders: each one's number
        ctx.fillStyle = "#7a0000"; ctx.font = "12px sans-serif";
        ctx.fillText("intruder " + (i - D.n), q[0] + rad + 3, q[1] - rad);
      }
      if (r === ROLE.UAV) { ctx.lineWidth = 2; ctx.strokeStyle = "#e08a00"; ctx.stroke(); }
      else if (r !== ROLE.DEAD) {
        ctx.lineWidth = 1; ctx.strokeStyle = "rgba(0,0,0,0.45)"; ctx.stroke();
        ctx.beginPath(); ctx.arc(q[0] - rad * 0.35, q[1] - rad * 0.35, rad * 0.3, 0, 2 * Math.PI);
        ctx.fillStyle = "rgba(255,255,255,0.35)"; ctx.fill();
      }
    }
    updateText();
  }
  function updateText() {
    const f = frame, t = ticks[f];
    const ph = D.phaseNames[dispPhase[f]] || "-";
    let alive = 0;
    for (let i = 0; i < D.n; i++) { const r = role[f * M + i]; if (r && r !== ROLE.DEAD) alive++; }
    const h = head[f];
    const tt = (Math.round(t * 100) / 100).toString();
    tickEl.textContent = "tick " + tt;
    document.title = "duavnet replay \u00b7 tick " + tt + " \u00b7 " + ph;
    let rec = "";
    if (D.record.success !== undefined) rec = D.record.success ?
      "success at t = " + D.record.mission_time : "failure (t = " + D.record.end_time + ")";
    // everything from the trace file goes through esc(): it is text, never markup
    hud.innerHTML = "<b>tick " + esc(tt) + "</b> &nbsp; phase <b>" + esc(ph) + "</b><br>" +
      "largest cluster: " + (h >= 0 ? "CH " + esc(h) + ", " + esc(headSize[f]) + " UAVs" :
      "none") + " &middot; clusters " + esc(nClusters[f]) + " &middot; alive dUAVs " +
      esc(alive) + "/" + esc(D.n) + intrudersText(f) + "<br>frame " + esc(f + 1) + "/" +
      esc(F) +
      (D.sourceFrames > F ? " (of " + esc(D.sourceFrames) + " sampled)" : "") +
      "<br>seed " + esc(D.seed) + " &middot; config " + esc(D.configHash) +
      (rec ? "<br>" + esc(rec) : "");
    const E = D.events, lines = [];
    for (let k = 0; k < E.t.length && E.t[k] <= t; k++) {
      const more = detailText(E.d[k]);
      lines.push("t = " + plain(E.t[k]) + "  " + String(E.kinds[E.k[k]]).replace(/_/g, " ") +
        (E.n[k] >= 0 ? ", dUAV " + E.n[k] : "") + (more ? ": " + more : ""));
      if (lines.length > 6) lines.shift();
    }
    evEl.textContent = lines.join("\n");
    if (+slider.value !== f) slider.value = f;
  }
  function intrudersText(f) {  // several intruders: how many are still in the zone
    if (M === D.n + 1) return "";
    let inside = 0;
    for (let u = D.n; u < M; u++) {
      const p = P(f, u);
      if (p && p.every((c, a) => c >= 0 && c <= Z[a])) inside++;
    }
    return " &middot; intruders in the zone " + esc(inside) + "/" + esc(M - D.n);
  }
  function frameOf(tk) {  // last frame with tick <= tk
    let lo = 0, hi = F - 1;
    if (tk >= ticks[hi]) return hi;
    while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (ticks[mid] <= tk) lo = mid;
      else hi = mid - 1; }
    return lo;
  }
  function seek(i) {
    frame = Math.max(0, Math.min(F - 1, i | 0));
    simTick = ticks[frame]; dirty = true;
  }
  function play() {
    if (frame >= F - 1) seek(0);
    playing = true; lastT = null; playBtn.innerHTML = "&#10074;&#10074; pause";
  }
  function pause() { playing = false; playBtn.innerHTML = "&#9654; play"; }
  function loop(now) {
    if (playing) {
      if (lastT !== null) {
        simTick += Math.min(0.25, (now - lastT) / 1000) * (+speedSel.value);
        const f = frameOf(simTick);
        if (f !== frame) { frame = f; dirty = true; }
        if (frame >= F - 1) pause();
      }
      lastT = now;
    }
    if (dirty) draw();
    requestAnimationFrame(loop);
  }
  function resize() {
    dpr = window.devicePixelRatio || 1;
    W = Math.max(1, view.clientWidth); H = Math.max(1, view.clientHeight);
    canvas.width = Math.round(W * dpr); canvas.height = Math.round(H * dpr);
    dirty = true;
  }
  // speeds: ticks per second; default makes the whole run last about a minute
  const spanT = ticks[F - 1] - ticks[0];
  const speeds = [5, 10, 25, 50, 100, 200, 400, 800, 1600];
  let best = speeds[0];
  for (const s of speeds) if (Math.abs(Math.log(s * 60 / Math.max(spanT, 1))) <
    Math.abs(Math.log(best * 60 / Math.max(spanT, 1)))) best = s;
  for (const s of speeds) {
    const o = document.createElement("option"); o.value = s; o.textContent = s + " ticks/s";
    if (s === best) o.selected = true;
    speedSel.appendChild(o);
  }
  function drawStrip() {  // the shown phase along the time axis
    const st = document.getElementById("strip"), w = Math.max(1, st.clientWidth);
    st.width = w; st.height = 5;
    const sc = st.getContext("2d");
    const cols = { cluster: "#c8ccd4", chase: "#2f6fd6", escort: "#2ca02c" };
    for (let x = 0; x < w; x++) {
      const f = Math.min(F - 1, Math.floor(x * F / w));
      sc.fillStyle = cols[D.phaseNames[dispPhase[f]]] || "#999";
      sc.fillRect(x, 0, 1, 5);
    }
  }
  slider.max = F - 1;
  slider.addEventListener("input", () => { seek(+slider.value); });
  playBtn.addEventListener("click", () => { playing ? pause() : play(); });
  for (const el of [byCluster, follow, shadows]) el.addEventListener("change", () => {
    dirty = true; });
  let drag = null;
  view.addEventListener("pointerdown", (e) => {
    drag = [e.clientX, e.clientY]; view.classList.add("drag");
    view.setPointerCapture(e.pointerId);
  });
  view.addEventListener("pointermove", (e) => {
    if (!drag) return;
    cam.yaw -= (e.clientX - drag[0]) * 0.008;
    cam.pitch = Math.max(-1.45, Math.min(1.45, cam.pitch + (e.clientY - drag[1]) * 0.008));
    drag = [e.clientX, e.clientY]; dirty = true;
  });
  const endDrag = () => { drag = null; view.classList.remove("drag"); };
  view.addEventListener("pointerup", endDrag);
  view.addEventListener("pointercancel", endDrag);
  view.addEventListener("wheel", (e) => {
    e.preventDefault();
    cam.dist = Math.max(0.2 * big, Math.min(8 * big, cam.dist * Math.exp(e.deltaY * 0.001)));
    dirty = true;
  }, { passive: false });
  view.addEventListener("dblclick", () => {
    cam.yaw = -0.95; cam.pitch = 0.38; cam.dist = fitDist(); dirty = true; });
  window.addEventListener("keydown", (e) => {
    if (e.target && e.target.tagName === "SELECT") return;
    if (e.code === "Space") { e.preventDefault(); playing ? pause() : play(); }
    else if (e.code === "ArrowRight") { pause(); seek(frame + 1); }
    else if (e.code === "ArrowLeft") { pause(); seek(frame - 1); }
  });
  window.addEventListener("resize", () => { resize(); drawStrip(); });
  function pixelStats() {  // for tests: counts of non-background, red and dark pixels
    const img = ctx.getImageData(0, 0, canvas.width, canvas.height).data;
    let painted = 0, red = 0, dark = 0;
    for (let k = 0; k < img.length; k += 4) {
      const r = img[k], g = img[k + 1], b = img[k + 2];
      if (Math.abs(r - BG[0]) + Math.abs(g - BG[1]) + Math.abs(b - BG[2]) > 24) painted++;
      if (r > 190 && g < 80 && b < 80) red++;
      if (r < 40 && g < 40 && b < 40) dark++;
    }
    return { painted: painted, red: red, dark: dark, total: img.length / 4 };
  }
  window.duavnetReplay = {
    frameCount: F,
    tick: () => ticks[frame],
    frame: () => frame,
    phase: () => D.phaseNames[dispPhase[frame]],
    play: play, pause: pause, seek: (i) => { seek(i); draw(); },
    seekTick: (t) => { seek(frameOf(t)); draw(); },
    isPlaying: () => playing,
    pixelStats: pixelStats,
    scaleLabels: () => scaleLabels,
    camera: cam,
  };
  resize();
  cam.dist = fitDist();
  drawStrip();
  draw();
  requestAnimationFrame(loop);
})();
