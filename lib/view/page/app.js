// dq view: the page for a dataset, an evaluation or a run folder (lib/view/view.h lists the
// server's API). Plain DOM, 2-D canvas plots and a small WebGL point renderer of its own; nothing
// is fetched from anywhere but this server. window.dqReady turns true once the view is drawn.
"use strict";

const $ = (id) => document.getElementById(id);
window.dqReady = false;

function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "class") e.className = v;
    else if (k === "text") e.textContent = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  for (const c of children) if (c !== null && c !== undefined) e.append(c);
  return e;
}

function showError(msg) {
  const e = $("error");
  e.hidden = false;
  e.textContent = msg;
  console.error("dq view: " + msg);
}

async function getJson(url) {
  const r = await fetch(url);
  if (!r.ok) throw new Error(url + ": " + r.status + " " + (await r.text()).trim());
  return r.json();
}

const pct = (x) => (x === null || x === undefined ? "–" : Math.round(100 * x) + "%");
const fmtNum = (x) => (typeof x !== "number" ? String(x) : x === 0 ? "0" : Math.abs(x) >= 1e4 || Math.abs(x) < 1e-3 ? x.toExponential(1) : String(+x.toPrecision(3)));
const COLORS = ["#2457a6", "#c0392b", "#1b7f3b", "#d68910", "#7d3c98", "#17a2b8", "#555"];

// ---- 2-D plots ----------------------------------------------------------------------------
// series: [{name, x: [...], y: [...], color}], opts: {marker, phases: [{x, name, success}], logy}
function plot(canvas, series, opts = {}) {
  const dpr = window.devicePixelRatio || 1;
  const W = canvas.clientWidth || 400, H = canvas.clientHeight || 170;
  canvas.width = W * dpr;
  canvas.height = H * dpr;
  const g = canvas.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.fillStyle = "#fff";
  g.fillRect(0, 0, W, H);
  const L = 52, R = 8, B = 22;
  // The title and legend first, wrapped over as many rows as they need: the plot starts below.
  g.font = "11px system-ui, sans-serif";
  const items = [], rowH = 14;
  let lx = L + 4, ly = 13;
  if (opts.title) { g.font = "600 11px system-ui, sans-serif"; items.push({title: opts.title, x: lx, y: ly}); lx += 12 + g.measureText(opts.title).width; g.font = "11px system-ui, sans-serif"; }
  series.forEach((s, k) => {
    const w = 20 + g.measureText(s.name).width;
    if (lx + w > W - R && lx > L + 4) { lx = L + 4; ly += rowH; }
    items.push({s, k, x: lx, y: ly});
    lx += w;
  });
  const T = ly + 7;
  const ty = (v) => (opts.logy ? Math.log10(Math.max(v, 1e-12)) : v);
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const s of series)
    for (let i = 0; i < s.y.length; i++) {
      if (typeof s.y[i] !== "number" || !isFinite(s.y[i]) || (opts.logy && s.y[i] <= 0)) continue;
      x0 = Math.min(x0, s.x[i]); x1 = Math.max(x1, s.x[i]);
      y0 = Math.min(y0, ty(s.y[i])); y1 = Math.max(y1, ty(s.y[i]));
    }
  if (!isFinite(x0)) { g.fillStyle = "#888"; g.fillText("no data", L, T + 20); return; }
  if (x1 === x0) x1 = x0 + 1;
  if (y1 === y0) { y1 += 0.5; y0 -= 0.5; }
  const pad = (y1 - y0) * 0.06; y0 -= pad; y1 += pad;
  const px = (x) => L + ((x - x0) / (x1 - x0)) * (W - L - R);
  const py = (y) => T + (1 - (ty(y) - y0) / (y1 - y0)) * (H - T - B);
  g.strokeStyle = "#ccc"; g.lineWidth = 1;
  g.strokeRect(L, T, W - L - R, H - T - B);
  g.fillStyle = "#555"; g.font = "11px system-ui, sans-serif";
  for (let k = 0; k <= 4; k++) {
    const yv = y0 + (k / 4) * (y1 - y0), yy = T + (1 - k / 4) * (H - T - B);
    g.fillText(fmtNum(opts.logy ? Math.pow(10, yv) : yv), 2, yy + 4);
    g.beginPath(); g.moveTo(L, yy); g.lineTo(W - R, yy); g.strokeStyle = "#eee"; g.stroke();
  }
  g.fillText(fmtNum(x0), L, H - 6);
  g.fillText(fmtNum(x1) + (opts.xlabel ? " " + opts.xlabel : ""), W - R - 60, H - 6);
  for (const p of opts.phases || []) {
    const xx = px(p.x);
    g.strokeStyle = p.success ? "#1b7f3b" : "#b3261e"; g.setLineDash([4, 3]);
    g.beginPath(); g.moveTo(xx, T); g.lineTo(xx, H - B); g.stroke(); g.setLineDash([]);
    g.fillStyle = g.strokeStyle; g.fillText(p.name, xx + 3, T + 10);
  }
  series.forEach((s, k) => {
    g.strokeStyle = s.color || COLORS[k % COLORS.length]; g.lineWidth = 1.5;
    g.beginPath();
    let pen = false;
    for (let i = 0; i < s.y.length; i++) {
      if (typeof s.y[i] !== "number" || !isFinite(s.y[i]) || (opts.logy && s.y[i] <= 0)) { pen = false; continue; }
      if (pen) g.lineTo(px(s.x[i]), py(s.y[i])); else g.moveTo(px(s.x[i]), py(s.y[i]));
      pen = true;
    }
    g.stroke();
  });
  for (const it of items) {
    if (it.title) { g.fillStyle = "#333"; g.font = "600 11px system-ui, sans-serif"; g.fillText(it.title, it.x, it.y); g.font = "11px system-ui, sans-serif"; continue; }
    g.fillStyle = it.s.color || COLORS[it.k % COLORS.length];
    g.fillRect(it.x, it.y - 8, 10, 8); g.fillStyle = "#333"; g.fillText(it.s.name, it.x + 13, it.y);
  }
  if (opts.marker !== undefined && opts.marker !== null) {
    const xx = px(opts.marker);
    g.strokeStyle = "#000"; g.lineWidth = 1.5;
    g.beginPath(); g.moveTo(xx, T); g.lineTo(xx, H - B); g.stroke();
  }
}

// ---- the cloud: a small WebGL point renderer (2-D canvas if WebGL is missing) ---------------
function mat4mul(a, b) {
  const o = new Float32Array(16);
  for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++) {
    let s = 0;
    for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
    o[c * 4 + r] = s;
  }
  return o;
}
function perspective(fovy, aspect, near, far) {
  const f = 1 / Math.tan(fovy / 2), nf = 1 / (near - far);
  return new Float32Array([f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) * nf, -1, 0, 0, 2 * far * near * nf, 0]);
}
function lookAt(eye, at, up) {
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const norm = (v) => { const n = Math.hypot(...v) || 1; return v.map((x) => x / n); };
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const z = norm(sub(eye, at)), x = norm(cross(up, z)), y = cross(z, x);
  return new Float32Array([x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0, -dot(x, eye), -dot(y, eye), -dot(z, eye), 1]);
}

class CloudView {
  constructor(canvas, box) {
    this.canvas = canvas;
    this.box = box;
    this.center = [0, 1, 2].map((k) => (box.min[k] + box.max[k]) / 2);
    this.yaw = -2.4; this.pitch = 0.55;
    this.dist = 1.9 * Math.hypot(...[0, 1, 2].map((k) => box.max[k] - box.min[k])) / 2 + 0.3;
    this.n = 0;
    this.gl = canvas.getContext("webgl", {preserveDrawingBuffer: true, antialias: true});
    if (this.gl) this.initGl(); else this.g2 = canvas.getContext("2d");
    let drag = null;
    canvas.addEventListener("pointerdown", (e) => { drag = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); });
    canvas.addEventListener("pointerup", () => { drag = null; });
    canvas.addEventListener("pointermove", (e) => {
      if (!drag) return;
      this.yaw -= (e.clientX - drag[0]) * 0.01;
      this.pitch = Math.max(-1.5, Math.min(1.5, this.pitch + (e.clientY - drag[1]) * 0.01));
      drag = [e.clientX, e.clientY];
      this.draw();
    });
    canvas.addEventListener("wheel", (e) => { e.preventDefault(); this.dist *= Math.exp(e.deltaY * 0.001); this.draw(); }, {passive: false});
    this.boxLines();
  }
  initGl() {
    const gl = this.gl;
    const sh = (type, src) => { const s = gl.createShader(type); gl.shaderSource(s, src); gl.compileShader(s); return s; };
    const p = gl.createProgram();
    gl.attachShader(p, sh(gl.VERTEX_SHADER, "attribute vec3 pos; attribute vec3 col; uniform mat4 mvp; uniform float size; varying vec3 c;" +
      "void main() { gl_Position = mvp * vec4(pos, 1.0); gl_PointSize = size; c = col; }"));
    gl.attachShader(p, sh(gl.FRAGMENT_SHADER, "precision mediump float; varying vec3 c; void main() { gl_FragColor = vec4(c, 1.0); }"));
    gl.linkProgram(p);
    this.prog = p;
    this.loc = {pos: gl.getAttribLocation(p, "pos"), col: gl.getAttribLocation(p, "col"), mvp: gl.getUniformLocation(p, "mvp"), size: gl.getUniformLocation(p, "size")};
    this.pbuf = gl.createBuffer(); this.cbuf = gl.createBuffer();
    this.lpbuf = gl.createBuffer(); this.lcbuf = gl.createBuffer();
    gl.enable(gl.DEPTH_TEST);
  }
  boxLines() {  // the workspace box's 12 edges and the base frame's axes
    const a = this.box.min, b = this.box.max, v = [];
    const corners = [];
    for (let i = 0; i < 8; i++) corners.push([i & 1 ? b[0] : a[0], i & 2 ? b[1] : a[1], i & 4 ? b[2] : a[2]]);
    for (let i = 0; i < 8; i++) for (const bit of [1, 2, 4]) if (!(i & bit)) v.push(...corners[i], ...corners[i | bit]);
    const col = []; for (let i = 0; i < v.length / 3; i++) col.push(0.45, 0.5, 0.55);
    const axes = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];
    axes.forEach((ax) => { v.push(0, 0, 0, ax[0] * 0.15, ax[1] * 0.15, ax[2] * 0.15); col.push(...ax, ...ax); });
    this.lines = new Float32Array(v); this.lineCols = new Float32Array(col);
    if (this.gl) {
      const gl = this.gl;
      gl.bindBuffer(gl.ARRAY_BUFFER, this.lpbuf); gl.bufferData(gl.ARRAY_BUFFER, this.lines, gl.STATIC_DRAW);
      gl.bindBuffer(gl.ARRAY_BUFFER, this.lcbuf); gl.bufferData(gl.ARRAY_BUFFER, this.lineCols, gl.STATIC_DRAW);
    }
  }
  // buffer: uint32 n, n x 3 float32 xyz, n x 3 uint8 rgb (view.h)
  setCloud(buffer) {
    const n = new DataView(buffer).getUint32(0, true);
    this.n = n;
    this.xyz = new Float32Array(buffer, 4, 3 * n);
    this.rgb = new Uint8Array(buffer, 4 + 12 * n, 3 * n);
    if (this.gl) {
      const gl = this.gl;
      gl.bindBuffer(gl.ARRAY_BUFFER, this.pbuf); gl.bufferData(gl.ARRAY_BUFFER, this.xyz, gl.DYNAMIC_DRAW);
      gl.bindBuffer(gl.ARRAY_BUFFER, this.cbuf); gl.bufferData(gl.ARRAY_BUFFER, this.rgb, gl.DYNAMIC_DRAW);
    }
    this.draw();
  }
  mvp() {
    const c = this.center, d = this.dist;
    const eye = [c[0] + d * Math.cos(this.pitch) * Math.cos(this.yaw), c[1] + d * Math.cos(this.pitch) * Math.sin(this.yaw), c[2] + d * Math.sin(this.pitch)];
    return mat4mul(perspective(0.8, this.canvas.width / this.canvas.height, 0.02, 20), lookAt(eye, c, [0, 0, 1]));
  }
  resize() {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.round(this.canvas.clientWidth * dpr) || 600, h = Math.round(this.canvas.clientHeight * dpr) || 420;
    if (this.canvas.width !== w || this.canvas.height !== h) { this.canvas.width = w; this.canvas.height = h; }
  }
  draw() {
    this.resize();
    const m = this.mvp();
    if (!this.gl) return this.draw2d(m);
    const gl = this.gl, L = this.loc;
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.clearColor(0.067, 0.094, 0.125, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.useProgram(this.prog);
    gl.uniformMatrix4fv(L.mvp, false, m);
    gl.uniform1f(L.size, Math.max(2, 3 * (window.devicePixelRatio || 1)));
    const bind = (pb, cb, ctype, norm) => {
      gl.bindBuffer(gl.ARRAY_BUFFER, pb); gl.enableVertexAttribArray(L.pos); gl.vertexAttribPointer(L.pos, 3, gl.FLOAT, false, 0, 0);
      gl.bindBuffer(gl.ARRAY_BUFFER, cb); gl.enableVertexAttribArray(L.col); gl.vertexAttribPointer(L.col, 3, ctype, norm, 0, 0);
    };
    bind(this.lpbuf, this.lcbuf, gl.FLOAT, false);
    gl.drawArrays(gl.LINES, 0, this.lines.length / 3);
    if (this.n > 0) {
      bind(this.pbuf, this.cbuf, gl.UNSIGNED_BYTE, true);
      gl.drawArrays(gl.POINTS, 0, this.n);
    }
  }
  draw2d(m) {
    const g = this.g2, W = this.canvas.width, H = this.canvas.height;
    g.fillStyle = "#111820"; g.fillRect(0, 0, W, H);
    const proj = (x, y, z) => {
      const cx = m[0] * x + m[4] * y + m[8] * z + m[12], cy = m[1] * x + m[5] * y + m[9] * z + m[13], cw = m[3] * x + m[7] * y + m[11] * z + m[15];
      return [(cx / cw * 0.5 + 0.5) * W, (0.5 - cy / cw * 0.5) * H, cw];
    };
    g.strokeStyle = "#73808c";
    for (let i = 0; i < this.lines.length; i += 6) {
      const a = proj(this.lines[i], this.lines[i + 1], this.lines[i + 2]), b = proj(this.lines[i + 3], this.lines[i + 4], this.lines[i + 5]);
      g.beginPath(); g.moveTo(a[0], a[1]); g.lineTo(b[0], b[1]); g.stroke();
    }
    for (let i = 0; i < this.n; i++) {
      const p = proj(this.xyz[3 * i], this.xyz[3 * i + 1], this.xyz[3 * i + 2]);
      if (p[2] <= 0) continue;
      g.fillStyle = `rgb(${this.rgb[3 * i]},${this.rgb[3 * i + 1]},${this.rgb[3 * i + 2]})`;
      g.fillRect(p[0] - 1, p[1] - 1, 3, 3);
    }
  }
}

// ---- dataset ------------------------------------------------------------------------------
async function showDataset(summary) {
  const list = await getJson("/api/episodes");
  const rows = list.map((e) => el("tr", {class: "episode", "data-index": e.index},
    el("td", {text: e.name}), el("td", {class: e.outcome === "success" ? "ok" : "bad", text: e.outcome}),
    el("td", {class: "num", text: e.frames}), el("td", {class: "num", text: e.duration.toFixed(1) + " s"})));
  const table = el("table", {id: "episodes"}, el("tr", {}, el("th", {text: "episode"}), el("th", {text: "outcome"}),
    el("th", {text: "frames"}), el("th", {text: "duration"})), ...rows);
  const detail = el("section", {id: "episode"});
  $("main").replaceChildren(el("div", {class: "layout"}, el("div", {}, el("h2", {text: list.length + " episodes"}), table), detail));
  rows.forEach((r, i) => r.addEventListener("click", () => openEpisode(i, rows, detail)));
  if (list.length) await openEpisode(0, rows, detail);
  else window.dqReady = true;
}

let cloudAbort = null, cloudTimer = null;
async function openEpisode(i, rows, detail) {
  rows.forEach((r, k) => r.classList.toggle("selected", k === i));
  const ep = await getJson("/api/episode/" + i);
  const n = ep.t.length;
  const frameLabel = el("span", {id: "frame-label"});
  const scrub = el("input", {id: "scrub", type: "range", min: 0, max: Math.max(0, n - 1), value: 0, step: 1});
  const play = el("button", {id: "play", text: "play"});
  const phases = ep.phases.map((p) => el("span", {class: "chip " + (p.success ? "ok" : "bad"),
    text: p.name + (p.success ? " ✓ at frame " + p.frame : " ✗")}));
  const imgs = [];
  const cams = el("div", {class: "cams"}, ...ep.cameras.map((c, k) => {
    const color = c.has_color ? el("img", {alt: c.name + " colour", width: c.width, height: c.height}) : null;
    const depth = c.has_depth ? el("img", {alt: c.name + " depth", width: c.width, height: c.height}) : null;
    imgs.push({k, color, depth});
    return el("figure", {}, color, depth, el("figcaption", {text: `${c.name} (${c.model}, ${c.width}×${c.height}): colour, depth`}));
  }));
  const tcpCanvas = el("canvas", {id: "plot-tcp", class: "plot"});
  const handCanvas = el("canvas", {id: "plot-hand", class: "plot"});
  const codeCanvas = ep.hand_code || ep.executed_code ? el("canvas", {id: "plot-code", class: "plot"}) : null;
  const cloudCanvas = el("canvas", {id: "cloud"});
  const cloudInfo = el("div", {class: "muted", id: "cloud-info"});
  detail.replaceChildren(
    el("h2", {text: `${ep.name}: ${ep.task}, ${ep.outcome}, ${n} frames at ${ep.control_rate_hz} Hz (${ep.source}, operator ${ep.operator})`}),
    el("div", {}, ...phases, ep.notes ? el("span", {class: "muted", text: ep.notes}) : null),
    el("div", {class: "controls"}, play, scrub, frameLabel), cams,
    el("div", {class: "panels"},
      el("div", {}, tcpCanvas, handCanvas, codeCanvas,
        codeCanvas ? null : el("p", {class: "muted", text: "no derived/hand_code (dq reindex writes it)"})),
      el("div", {}, cloudCanvas, cloudInfo)));
  const cloud = new CloudView(cloudCanvas, ep.workspace);
  const phaseMarks = ep.phases.filter((p) => p.frame >= 0).map((p) => ({x: ep.t[p.frame], name: p.name, success: p.success}));
  const tcpSeries = ["x", "y", "z"].map((a, k) => ({name: "tcp " + a, x: ep.t, y: ep.tcp.map((p) => p[k])}));
  const handSeries = ep.hand_names.map((name, k) => ({name, x: ep.t, y: ep.hand.map((h) => h[k])}));
  const codeSeries = [];
  if (ep.hand_code) codeSeries.push({name: "hand_code", x: ep.t, y: ep.hand_code});
  if (ep.executed_code) codeSeries.push({name: "executed_code", x: ep.t, y: ep.executed_code});
  let f = 0, timer = null, firstCloud = true;
  const loadCloud = () => {
    if (cloudAbort) cloudAbort.abort();
    cloudAbort = new AbortController();
    const want = f;
    fetch(`/api/cloud/${i}/${want}`, {signal: cloudAbort.signal})
      .then((r) => (r.ok ? r.arrayBuffer() : r.text().then((t) => Promise.reject(new Error("cloud: " + t)))))
      .then((b) => {
        cloud.setCloud(b);
        cloudInfo.textContent = `frame ${want}: ${cloud.n} points (all cameras, base frame, cropped to the workspace box, ` +
          `${Math.round(ep.voxel_size * 10000) / 10} mm voxels: the training input). Drag to turn, wheel to zoom.`;
        if (firstCloud) { firstCloud = false; window.dqReady = true; }
      })
      .catch((e) => { if (e.name !== "AbortError") showError(e.message); });
  };
  const show = (k) => {
    f = Math.max(0, Math.min(n - 1, k));
    scrub.value = f;
    frameLabel.textContent = `frame ${f} / ${n - 1}, t = ${ep.t[f].toFixed(2)} s`;
    for (const im of imgs) {
      const has = (ep.cam_mask[f] >> im.k) & 1;
      if (im.color && has) im.color.src = `/img/${i}/${im.k}/${f}/color.png`;
      if (im.depth && has) im.depth.src = `/img/${i}/${im.k}/${f}/depth.png`;
    }
    const t = ep.t[f];
    plot(tcpCanvas, tcpSeries, {marker: t, phases: phaseMarks, title: "TCP position (m)", xlabel: "s"});
    plot(handCanvas, handSeries, {marker: t, phases: phaseMarks, title: "hand joints (rad)", xlabel: "s"});
    if (codeCanvas) plot(codeCanvas, codeSeries, {marker: t, phases: phaseMarks, title: "hand code", xlabel: "s"});
    clearTimeout(cloudTimer);
    cloudTimer = setTimeout(loadCloud, timer ? 250 : 60);
  };
  scrub.addEventListener("input", () => show(+scrub.value));
  play.addEventListener("click", () => {
    if (timer) { clearInterval(timer); timer = null; play.textContent = "play"; return; }
    play.textContent = "pause";
    timer = setInterval(() => { if (f >= n - 1) { clearInterval(timer); timer = null; play.textContent = "play"; } else show(f + 1); },
      1000 / (ep.control_rate_hz || 10));
  });
  document.onkeydown = (e) => { if (e.key === "ArrowRight") show(f + 1); if (e.key === "ArrowLeft") show(f - 1); };
  show(0);
}

// ---- evaluation ---------------------------------------------------------------------------
function cellText(c) {
  if (!c) return "–";
  const ci = c.ci_low !== null && c.ci_high !== null ? `, CI ${Math.round(100 * c.ci_low)}–${Math.round(100 * c.ci_high)}%` : "";
  return `${pct(c.rate)} (${c.successes}/${c.trials}${ci})`;
}
function resultsTable(t, id) {
  const head = el("tr", {}, el("th", {text: "Policy"}), ...t.phases.map((p) => el("th", {text: p})), el("th", {text: "Avg."}));
  const rows = t.rows.map((r) => el("tr", {class: "result"}, el("td", {text: r.policy}),
    ...t.phases.map((p) => el("td", {class: "num", text: cellText(r.cells[p])})),
    el("td", {class: "num", text: r.average === null ? "–" : (100 * r.average).toFixed(2) + "%"})));
  return el("table", {id}, head, ...rows);
}
function ratesChart(canvas, t) {  // grouped bars: each policy's success rate per phase
  const dpr = window.devicePixelRatio || 1, W = canvas.clientWidth || 500, H = canvas.clientHeight || 180;
  canvas.width = W * dpr; canvas.height = H * dpr;
  const g = canvas.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.fillStyle = "#fff"; g.fillRect(0, 0, W, H);
  const L = 36, B = 22, T = 18, groups = t.phases.length, per = t.rows.length;
  const gw = (W - L - 10) / Math.max(1, groups);
  g.font = "11px system-ui, sans-serif";
  for (let k = 0; k <= 4; k++) {
    const y = T + (1 - k / 4) * (H - T - B);
    g.strokeStyle = "#eee"; g.beginPath(); g.moveTo(L, y); g.lineTo(W - 10, y); g.stroke();
    g.fillStyle = "#555"; g.fillText(25 * k + "%", 2, y + 4);
  }
  t.phases.forEach((p, j) => {
    t.rows.forEach((r, k) => {
      const c = r.cells[p], rate = c ? c.rate : 0;
      const bw = (gw * 0.8) / per, x = L + j * gw + gw * 0.1 + k * bw, h = rate * (H - T - B);
      g.fillStyle = COLORS[k % COLORS.length];
      g.fillRect(x, H - B - h, Math.max(1, bw - 2), Math.max(1, h));
    });
    g.fillStyle = "#333"; g.fillText(p, L + j * gw + gw * 0.4, H - 6);
  });
  let lx = L;
  t.rows.forEach((r, k) => {
    g.fillStyle = COLORS[k % COLORS.length]; g.fillRect(lx, 4, 10, 8);
    g.fillStyle = "#333"; g.fillText(r.policy, lx + 13, 12); lx += 24 + g.measureText(r.policy).width;
  });
}
async function showEval(summary) {
  const ev = await getJson("/api/eval");
  const parts = [el("h2", {text: ev.title || summary.name})];
  if (ev.table) {
    parts.push(resultsTable(ev.table, "results"), el("p", {class: "muted", text: "CI: 95% Wilson score interval. Avg.: mean of the phase success rates."}));
    const c = el("canvas", {id: "rates", class: "plot"});
    parts.push(c);
    requestAnimationFrame(() => ratesChart(c, ev.table));
  } else parts.push(el("p", {class: "muted", text: "no results.csv yet (dq eval writes it when the trials are done)"}));
  const failed = ev.trials.filter((t) => !t.success).length;
  parts.push(el("h2", {text: `${ev.trials.length} trials, ${failed} failed (failures first)`}));
  const cards = ev.trials.map((t) => el("div", {class: "card trial " + (t.success ? "passed" : "failed")},
    el("div", {}, el("b", {text: `${t.policy} · trial ${t.trial}`}), el("span", {class: "muted", text: ` seed ${t.seed}, ${t.steps} steps${t.stop_reason ? ", " + t.stop_reason : ""} `}),
      el("a", {href: t.file, text: "json"})),
    el("div", {}, ...t.phases.map((p) => el("span", {class: "chip " + (p.success ? "ok" : "bad"), text: p.phase + (p.success ? " ✓" : " ✗")}))),
    t.video ? el("video", {src: t.video, controls: "", preload: "metadata", muted: ""}) : el("p", {class: "muted", text: "no video (dq eval --video)"}),
    t.plot ? el("img", {src: t.plot, alt: "top view", loading: "lazy"}) : null));
  parts.push(el("div", {class: "cards", id: "trials"}, ...cards));
  $("main").replaceChildren(...parts.filter((p) => p));
  requestAnimationFrame(() => { window.dqReady = true; });
}

// ---- run ----------------------------------------------------------------------------------
async function showRun(summary) {
  const run = await getJson("/api/run");
  const cols = run.loss.columns, rows = run.loss.rows;
  const ci = (name) => cols.indexOf(name);
  const xcol = ci("epoch") >= 0 ? ci("epoch") : 0;
  const series = cols.map((c, k) => ({name: c, k})).filter((s) => ["loss", "arm", "hand", "val"].includes(s.name))
    .map((s) => ({name: s.name, x: rows.map((r) => r[xcol]), y: rows.map((r) => r[s.k])}))
    .filter((s) => s.y.some((v) => typeof v === "number" && v > 0));
  const lossCanvas = el("canvas", {id: "loss", class: "plot"});
  const lrCanvas = ci("lr") >= 0 ? el("canvas", {id: "lr", class: "plot"}) : null;
  const lossAt = (epoch) => rows.find((r) => r[xcol] === epoch);
  const evals = run.evaluations;
  const ckRows = run.checkpoints.map((c) => {
    const r = lossAt(c.epoch), es = evals.filter((e) => e.checkpoint === c.name);
    return el("tr", {class: "checkpoint"}, el("td", {text: c.name}), el("td", {class: "num", text: (c.bytes / 1e6).toFixed(1) + " MB"}),
      el("td", {text: c.deployable ? "yes" : "no"}), el("td", {class: "num", text: r && ci("loss") >= 0 ? fmtNum(r[ci("loss")]) : "–"}),
      el("td", {class: "num", text: r && ci("val") >= 0 ? fmtNum(r[ci("val")]) : "–"}),
      el("td", {text: es.length ? es.map((e) => e.path + ": " + summarizeTable(e.table)).join("; ") : "–"}));
  });
  const parts = [el("h2", {text: `run ${run.name}: loss (log scale) over ${rows.length} epochs`}), lossCanvas, lrCanvas,
    run.loss_png ? el("p", {}, el("a", {href: run.loss_png, text: "loss.png (as dq train drew it)"})) : null,
    el("h2", {text: `checkpoints (${run.checkpoints.length})`}),
    run.checkpoints.length ? el("table", {id: "checkpoints"}, el("tr", {}, ...["checkpoint", "size", "deployable", "loss", "val", "evaluations"].map((h) => el("th", {text: h}))), ...ckRows)
      : el("p", {class: "muted", text: "no checkpoints/ (an exported run keeps only its final weights)"}),
    el("h2", {text: `evaluations found (${evals.length})`}),
    evals.length ? el("table", {id: "evaluations"}, el("tr", {}, ...["folder", "checkpoint", "policy", "results"].map((h) => el("th", {text: h}))),
      ...evals.map((e) => el("tr", {class: "evaluation"}, el("td", {text: e.path}), el("td", {text: e.checkpoint}), el("td", {text: e.policy}), el("td", {text: summarizeTable(e.table)}))))
      : el("p", {class: "muted", text: "none next to the run (an evaluation folder whose provenance.json names this run or a checkpoint, within two levels of the run's parent folder)"}),
    el("h2", {text: "run.json"}),
    el("table", {id: "facts"}, ...Object.entries(run.run).map(([k, v]) => el("tr", {}, el("th", {text: k}), el("td", {text: String(v)})))),
    el("details", {open: ""}, el("summary", {text: "configuration (train_config.json)"}), el("pre", {id: "config", text: JSON.stringify(run.config, null, 2)}))];
  $("main").replaceChildren(...parts.filter((p) => p));
  requestAnimationFrame(() => {
    plot(lossCanvas, series, {logy: true, title: "loss", xlabel: cols[xcol]});
    if (lrCanvas) plot(lrCanvas, [{name: "lr", x: rows.map((r) => r[xcol]), y: rows.map((r) => r[ci("lr")])}], {title: "learning rate", xlabel: cols[xcol]});
    window.dqReady = true;
  });
}
function summarizeTable(t) {
  if (!t) return "no table";
  return t.rows.map((r) => r.policy + " " + t.phases.map((p) => p + " " + pct(r.cells[p] && r.cells[p].rate)).join(", ")).join("; ");
}

(async () => {
  try {
    const s = await getJson("/api/summary");
    document.title = "dq view: " + s.name;
    $("title").textContent = "dq view · " + s.kind + " · " + s.name;
    $("subtitle").textContent = s.path;
    if (s.kind === "dataset") await showDataset(s);
    else if (s.kind === "eval") await showEval(s);
    else await showRun(s);
  } catch (e) {
    showError(e.message);
  }
})();
