"""The replay page's HTML, CSS and JavaScript (one template, no network, no libraries).

:func:`benchmarks.replay.command.build_replay_page` puts the recordings' data (base64 typed arrays
in a JSON script element) where ``__REPLAY_DATA__`` stands. The page draws one panel per recording
on a shared clock: the map (storage nodes in their sector's colour), sectors shaded red by open
tasks (or by the forecast when recorded), open tasks as dark red squares, robots as discs by
state with a line to their target, and the ends of pre-positioning legs for two minutes (green
ring: guided, red cross: misguided). Charts below: open tasks and rolling mean pickup time of
every recording, and each recording's robot-time shares by state.

Under traffic (a recording with ``tick_nodes``) robots move cell by cell as planned and a robot
blocked by another is ringed in black.

``window.replay`` lets tests and users drive it: ``panelCount()``, ``robotCount(p)`` (robots
drawn in panel ``p`` in the last frame), ``blockedCount(p)`` (of them, ringed as blocked),
``time()``, ``setTime(t)``, ``setStep(k)``, ``play()``, ``pause()``, ``playing()``,
``worldToPixel(p, x, y)``, ``robotPixel(p, r)``, ``stateColour(s)``, ``select(p, r)`` and
``benchmark(ms)`` (a promise of the frames per second reached and the draw time while playing).
"""

TEMPLATE = r"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>warehouse replay</title>
<style>
body { font: 13px system-ui, sans-serif; margin: 10px; background: #fafafa; color: #222; }
#controls { display: flex; gap: 10px; align-items: center; flex-wrap: wrap; margin-bottom: 8px; }
#scrub { flex: 1; min-width: 200px; }
#panels { display: flex; gap: 10px; align-items: flex-start; }
.panel { background: #fff; border: 1px solid #ccc; padding: 6px; }
.panel h3 { margin: 0 0 4px 0; font-size: 14px; }
.panel .sum { color: #555; margin-bottom: 4px; }
canvas { display: block; }
#charts canvas { margin-top: 6px; background: #fff; border: 1px solid #ccc; }
#info { margin-top: 6px; white-space: pre; font-family: monospace; font-size: 12px; }
.legend span { display: inline-block; width: 10px; height: 10px; margin: 0 3px 0 10px; }
</style></head>
<body>
<div id="controls">
  <button id="play">play</button>
  <label>speed <select id="speed">
    <option value="1">1x</option><option value="10">10x</option><option value="30">30x</option>
    <option value="60" selected>60x</option><option value="120">120x</option>
    <option value="300">300x</option><option value="600">600x</option></select></label>
  <label>shade <select id="shade"><option value="open">open tasks</option>
    <option value="forecast">forecast</option></select></label>
  <input id="scrub" type="range" min="0" value="0" step="1">
  <span id="clock"></span>
</div>
<div class="legend" id="legend"></div>
<div id="panels"></div>
<div id="info">click a robot to see its state, target and history</div>
<div id="charts"></div>
<script id="replay-data" type="application/json">__REPLAY_DATA__</script>
<script>
"use strict";
const DATA = JSON.parse(document.getElementById("replay-data").textContent);
const CTOR = { f8: Float64Array, f4: Float32Array, i4: Int32Array, i2: Int16Array,
  i1: Int8Array, u1: Uint8Array };
function decode(a) {
  const bin = atob(a.b64), bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return new CTOR[a.dtype](bytes.buffer);
}
const STATE_COLOURS = [[90, 90, 90], [245, 140, 20], [140, 60, 200], [30, 160, 60]];
const STATE_NAMES = ["idle", "to pickup", "pre-positioning", "loaded"];
const KIND_NAMES = ["to pickup", "pre-position", "loaded"];
const LINE_COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2"];
const rgb = (c) => `rgb(${c[0]},${c[1]},${c[2]})`;
const map = {};
for (const [k, v] of Object.entries(DATA.map)) map[k] = decode(v);
const N = map.node_xy.length / 2;
let minX = Infinity, minY = Infinity, maxX = -Infinity, maxY = -Infinity;
for (let i = 0; i < N; i++) {
  const x = map.node_xy[2 * i], y = map.node_xy[2 * i + 1];
  minX = Math.min(minX, x); maxX = Math.max(maxX, x);
  minY = Math.min(minY, y); maxY = Math.max(maxY, y);
}
const LAM = DATA.num_sectors;
const panels = DATA.recordings.map((rec, p) => {
  const a = {};
  for (const [k, v] of Object.entries(rec.arrays)) a[k] = decode(v);
  const R = rec.meta.num_robots, S = a.step_s.length, L = a.leg_robot.length;
  const legLo = new Int32Array(R).fill(0), legHi = new Int32Array(R).fill(0);
  for (let i = L - 1; i >= 0; i--) legLo[a.leg_robot[i]] = i;
  for (let i = 0; i < L; i++) legHi[a.leg_robot[i]] = i + 1;
  for (let r = 0; r < R; r++) if (legHi[r] === 0) legLo[r] = 0;
  // firstOpen[k]: the first task not picked up by snapshot k, the first i whose running
  // maximum of pickup times exceeds the snapshot time (non-decreasing in k).
  const T = a.task_publish_s.length, firstOpen = new Int32Array(S), runMax = new Float64Array(T);
  for (let i = 0, mx = -Infinity; i < T; i++) {
    const v = Number.isNaN(a.task_pickup_s[i]) ? Infinity : a.task_pickup_s[i];
    mx = Math.max(mx, v); runMax[i] = mx;
  }
  for (let k = 0, f = 0; k < S; k++) {
    while (f < T && runMax[f] <= a.step_s[k]) f++;
    firstOpen[k] = f;
  }
  const pre = [];
  for (let i = 0; i < L; i++) if (a.leg_kind[i] === 1) pre.push(i);
  pre.sort((i, j) => a.leg_end_s[i] - a.leg_end_s[j]);
  return { p, rec, meta: rec.meta, a, R, S, legLo, legHi, firstOpen, pre, drawn: 0,
    pos: new Float64Array(2 * R), selected: -1 };
});
const endS = Math.max(...panels.map((q) => q.a.step_s[q.S - 1]));
const dt = panels[0].meta.decision_interval_s;
let clock = 0, playing = false, lastReal = null, speed = 60, shade = "open";
const frameMs = [];
// ---------------------------------------------------------------- layout and map images
const width = Math.max(320, Math.min(900, (window.innerWidth - 40) / panels.length - 20));
const scale = (width - 10) / Math.max(1, maxX - minX);
const height = Math.ceil((maxY - minY) * scale) + 10;
const cell = Math.max(1.5, scale * 0.9);
const wx = (x) => 5 + (x - minX) * scale, wy = (y) => 5 + (y - minY) * scale;
function sectorPalette(k) {
  const h = (k * 0.618034) % 1, out = [];
  for (const base of [5, 3, 1]) {
    const v = (base + h * 6) % 6;
    out.push(Math.round(255 * (0.55 + 0.4 * (1 - Math.max(0, Math.min(1, Math.min(v, 4 - v)))))));
  }
  return out;
}
const background = document.createElement("canvas");
background.width = width; background.height = height;
{
  const g = background.getContext("2d");
  g.fillStyle = "#fafafa"; g.fillRect(0, 0, width, height);
  const roleColour = ["#d7d7d7", null, "#1e3c96", "#b4bece"];
  for (let i = 0; i < N; i++) {
    const role = map.node_role[i];
    g.fillStyle = role === 1 ? rgb(sectorPalette(Math.max(0, map.node_sector[i])))
      : roleColour[role];
    g.fillRect(wx(map.node_xy[2 * i]) - cell / 2, wy(map.node_xy[2 * i + 1]) - cell / 2,
      cell, cell);
  }
}
const sectorPaths = [];
for (let s = 0; s < LAM; s++) sectorPaths.push(new Path2D());
for (let i = 0; i < N; i++) {
  const s = map.node_sector[i];
  if (s >= 0 && map.node_role[i] === 1) {
    sectorPaths[s].rect(wx(map.node_xy[2 * i]) - cell / 2, wy(map.node_xy[2 * i + 1]) - cell / 2,
      cell, cell);
  }
}
const radius = Math.max(3, Math.min(7, scale * 1.3));
const panelBox = document.getElementById("panels");
for (const q of panels) {
  const div = document.createElement("div");
  div.className = "panel";
  const m = q.meta.metrics || {};
  const title = document.createElement("h3");
  title.textContent = `${q.meta.label || q.meta.policy || "recording " + q.p}`;
  const sum = document.createElement("div");
  sum.className = "sum";
  sum.textContent = `${q.meta.map}, seed ${q.meta.seed ?? "?"}, ${q.R} robots, ` +
    `${q.meta.num_tasks} tasks; MPT ${(m.mpt_min ?? NaN).toFixed(2)} min, ` +
    `MTR ${(100 * (m.mtr ?? 0)).toFixed(2)} %`;
  q.canvas = document.createElement("canvas");
  q.canvas.width = width; q.canvas.height = height;
  q.canvas.dataset.panel = String(q.p);
  q.ctx = q.canvas.getContext("2d");
  q.canvas.addEventListener("click", (ev) => {
    const box = q.canvas.getBoundingClientRect();
    pickRobot(q, ev.clientX - box.left, ev.clientY - box.top);
  });
  div.append(title, sum, q.canvas);
  panelBox.append(div);
}
document.getElementById("legend").innerHTML = STATE_NAMES.map((n, s) =>
  `<span style="background:${rgb(STATE_COLOURS[s])}"></span>${n}`).join("") +
  ` <span style="background:#dc1e1e"></span>open task` +
  ` &nbsp; rings: pre-positioning leg ended (green guided, red misguided)`;
const hasForecast = panels.some((q) => q.a.forecast_sum);
if (!hasForecast) document.getElementById("shade").disabled = true;
// ---------------------------------------------------------------- state at a time
function stepAt(q, t) {
  const s = q.a.step_s;
  let lo = 0, hi = q.S - 1;
  if (t <= s[0]) return 0;
  while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (s[mid] <= t) lo = mid; else hi = mid - 1; }
  return lo;
}
function tickAt(q, t) {  // under traffic: the tick at t, and how far into it
  const last = q.a.tick_nodes.length / q.R - 1;
  const f = Math.max(0, Math.min(last, t / q.meta.tick_s));
  const i0 = Math.floor(f);
  return [i0, Math.min(i0 + 1, last), f - i0];
}
function robotPosition(q, r, t, out) {
  const a = q.a;
  if (a.tick_nodes) {  // traffic: cell by cell, as planned
    const [i0, i1, w] = tickAt(q, t);
    const n0 = a.tick_nodes[i0 * q.R + r], n1 = a.tick_nodes[i1 * q.R + r];
    out[0] = map.node_xy[2 * n0] * (1 - w) + map.node_xy[2 * n1] * w;
    out[1] = map.node_xy[2 * n0 + 1] * (1 - w) + map.node_xy[2 * n1 + 1] * w;
    return -1;
  }
  let lo = q.legLo[r], hi = q.legHi[r] - 1;
  if (hi < lo || a.leg_start_s[lo] > t) {
    const n = a.robot_start[r];
    out[0] = map.node_xy[2 * n]; out[1] = map.node_xy[2 * n + 1];
    return -1;
  }
  while (lo < hi) {
    const mid = (lo + hi + 1) >> 1;
    if (a.leg_start_s[mid] <= t) lo = mid; else hi = mid - 1;
  }
  const leg = lo, p0 = a.leg_path_ptr[leg], p1 = a.leg_path_ptr[leg + 1] - 1;
  const m = a.leg_path_m;
  const d = Math.max(0, Math.min(m[p1], (t - a.leg_move_s[leg]) * q.meta.speed_mps));
  let j = p0, k = p1;
  while (j < k) { const mid = (j + k + 1) >> 1; if (m[mid] <= d) j = mid; else k = mid - 1; }
  const n0 = a.leg_path_node[j], n1 = a.leg_path_node[Math.min(j + 1, p1)];
  const gap = m[Math.min(j + 1, p1)] - m[j];
  const f = gap > 0 ? Math.max(0, Math.min(1, (d - m[j]) / gap)) : 0;
  out[0] = map.node_xy[2 * n0] * (1 - f) + map.node_xy[2 * n1] * f;
  out[1] = map.node_xy[2 * n0 + 1] * (1 - f) + map.node_xy[2 * n1 + 1] * f;
  return leg;
}
// ---------------------------------------------------------------- drawing
const tmp = new Float64Array(2);
function drawPanel(q, t) {
  const g = q.ctx, a = q.a, k = stepAt(q, t);
  g.drawImage(background, 0, 0);
  let shadeRow = null, top = 1;
  if (shade === "forecast" && a.forecast_sum) {
    let f = 0;
    while (f + 1 < a.forecast_step.length && a.forecast_step[f + 1] <= k) f++;
    shadeRow = a.forecast_sum.subarray(f * LAM, (f + 1) * LAM);
  } else {
    shadeRow = a.sector_open.subarray(k * LAM, (k + 1) * LAM);
  }
  for (let s = 0; s < LAM; s++) top = Math.max(top, shadeRow[s]);
  for (let s = 0; s < LAM; s++) {
    if (shadeRow[s] <= 0) continue;
    g.fillStyle = `rgba(220,30,30,${(0.6 * shadeRow[s] / top).toFixed(3)})`;
    g.fill(sectorPaths[s]);
  }
  g.fillStyle = "#a00000";
  const tk = a.step_s[k], pub = a.task_publish_s, pk = a.task_pickup_s;
  const ts = Math.max(2, cell);
  for (let i = q.firstOpen[k]; i < pub.length && pub[i] <= tk; i++) {
    if (pk[i] <= tk) continue;
    const n = a.task_pickup_node[i];
    g.fillRect(wx(map.node_xy[2 * n]) - ts / 2, wy(map.node_xy[2 * n + 1]) - ts / 2, ts, ts);
  }
  g.lineWidth = 2;
  for (let idx = 0; idx < q.pre.length; idx++) {
    const leg = q.pre[idx], e = a.leg_end_s[leg];
    if (e > t) break;
    if (e < t - 120) continue;
    const n = a.leg_path_node[a.leg_path_ptr[leg + 1] - 1];
    const x = wx(map.node_xy[2 * n]), y = wy(map.node_xy[2 * n + 1]);
    g.beginPath();
    if (a.leg_misled[leg]) {
      g.strokeStyle = "#e00000";
      g.moveTo(x - 5, y - 5); g.lineTo(x + 5, y + 5);
      g.moveTo(x + 5, y - 5); g.lineTo(x - 5, y + 5);
    } else {
      g.strokeStyle = "#00a000";
      g.arc(x, y, radius + 4, 0, 2 * Math.PI);
    }
    g.stroke();
  }
  g.lineWidth = 1;
  const row = k * q.R;
  for (let r = 0; r < q.R; r++) {
    robotPosition(q, r, t, tmp);
    q.pos[2 * r] = wx(tmp[0]); q.pos[2 * r + 1] = wy(tmp[1]);
    const target = a.robot_target[row + r];
    if (target >= 0) {
      g.strokeStyle = rgb(STATE_COLOURS[a.robot_state[row + r]]);
      g.beginPath(); g.moveTo(q.pos[2 * r], q.pos[2 * r + 1]);
      g.lineTo(wx(map.node_xy[2 * target]), wy(map.node_xy[2 * target + 1])); g.stroke();
    }
  }
  let drawn = 0, blocked = 0;
  const blockedRow = a.tick_blocked && a.tick_blocked.length
    ? Math.min(tickAt(q, t)[0], a.tick_blocked.length / q.R - 1) * q.R : -1;
  for (let r = 0; r < q.R; r++) {
    g.fillStyle = rgb(STATE_COLOURS[a.robot_state[row + r]]);
    g.beginPath(); g.arc(q.pos[2 * r], q.pos[2 * r + 1], radius, 0, 2 * Math.PI); g.fill();
    if (blockedRow >= 0 && a.tick_blocked[blockedRow + r]) {  // waiting for another robot
      g.strokeStyle = "#000"; g.lineWidth = 2; g.beginPath();
      g.arc(q.pos[2 * r], q.pos[2 * r + 1], radius + 2, 0, 2 * Math.PI); g.stroke();
      g.lineWidth = 1;
      blocked++;
    }
    drawn++;
  }
  q.blocked = blocked;
  if (q.selected >= 0) {
    g.strokeStyle = "#000"; g.lineWidth = 2; g.beginPath();
    g.arc(q.pos[2 * q.selected], q.pos[2 * q.selected + 1], radius + 3, 0, 2 * Math.PI);
    g.stroke(); g.lineWidth = 1;
  }
  q.drawn = drawn;
  q.step = k;
}
function fmt(t) {
  const h = Math.floor(t / 3600), m = Math.floor((t % 3600) / 60), s = Math.floor(t % 60);
  return `${h}:${String(m).padStart(2, "0")}:${String(s).padStart(2, "0")}`;
}
const scrub = document.getElementById("scrub");
const longest = panels.reduce((b, q) => (q.S > b.S ? q : b), panels[0]);
scrub.max = String(longest.S - 1);
function render() {
  const start = performance.now();
  for (const q of panels) drawPanel(q, clock);
  drawCharts();
  document.getElementById("clock").textContent =
    `${fmt(clock)} / ${fmt(endS)}  step ${stepAt(longest, clock)}`;
  scrub.value = String(stepAt(longest, clock));
  if (selection) showInfo();
  frameMs.push(performance.now() - start);
  if (frameMs.length > 600) frameMs.shift();
}
// ---------------------------------------------------------------- charts
const chartW = Math.max(600, panels.length * (width + 20) - 10), chartH = 130;
const chartBox = document.getElementById("charts");
const charts = [];
function lineChart(title, series) {
  const img = document.createElement("canvas");
  img.width = chartW; img.height = chartH;
  const g = img.getContext("2d");
  let top = 0;
  for (const s of series) for (const v of s.y) if (Number.isFinite(v)) top = Math.max(top, v);
  top = top > 0 ? top * 1.05 : 1;
  g.fillStyle = "#fff"; g.fillRect(0, 0, chartW, chartH);
  g.fillStyle = "#222"; g.fillText(`${title} (max ${top.toFixed(1)})`, 45, 12);
  series.forEach((s, i) => {
    g.strokeStyle = LINE_COLOURS[i % LINE_COLOURS.length]; g.beginPath();
    let pen = false;
    for (let k = 0; k < s.y.length; k++) {
      const v = s.y[k];
      if (!Number.isFinite(v)) { pen = false; continue; }
      const x = 40 + (s.x[k] / endS) * (chartW - 50), y = chartH - 15 - (v / top) * (chartH - 30);
      if (pen) g.lineTo(x, y); else g.moveTo(x, y);
      pen = true;
    }
    g.stroke();
    g.fillStyle = g.strokeStyle; g.fillText(s.name, 45 + 160 * i, chartH - 2);
  });
  return img;
}
function shareChart(q) {
  const img = document.createElement("canvas");
  img.width = chartW; img.height = chartH;
  const g = img.getContext("2d"), sh = q.a.state_share, x = q.a.step_s;
  g.fillStyle = "#fff"; g.fillRect(0, 0, chartW, chartH);
  const px = (k) => 40 + (x[k] / endS) * (chartW - 50), py = (v) => chartH - 15 - v * (chartH - 30);
  for (let s = 3; s >= 0; s--) {
    g.fillStyle = rgb(STATE_COLOURS[s]); g.beginPath(); g.moveTo(px(0), py(0));
    for (let k = 0; k < q.S; k++) {
      let c = 0;
      for (let u = 0; u <= s; u++) c += sh[4 * k + u];
      g.lineTo(px(k), py(c));
    }
    g.lineTo(px(q.S - 1), py(0)); g.closePath(); g.fill();
  }
  g.fillStyle = "#222";
  g.fillText(`robot-time shares by state, ${q.meta.label || q.meta.policy || q.p} ` +
    `(rolling ${q.meta.rolling_window_s / 60} min)`, 45, 12);
  return img;
}
function addChart(img) {
  const c = document.createElement("canvas");
  c.width = chartW; c.height = chartH;
  chartBox.append(c);
  charts.push({ img, c, g: c.getContext("2d") });
}
const names = panels.map((q) => q.meta.label || q.meta.policy || `recording ${q.p}`);
addChart(lineChart("open tasks", panels.map((q, i) =>
  ({ name: names[i], x: q.a.step_s, y: q.a.open_tasks }))));
addChart(lineChart("rolling mean pickup time, min", panels.map((q, i) =>
  ({ name: names[i], x: q.a.step_s, y: q.a.rolling_mpt_min }))));
for (const q of panels) addChart(shareChart(q));
function drawCharts() {
  const x = 40 + (clock / endS) * (chartW - 50);
  for (const ch of charts) {
    ch.g.drawImage(ch.img, 0, 0);
    ch.g.strokeStyle = "#000"; ch.g.beginPath(); ch.g.moveTo(x, 15); ch.g.lineTo(x, chartH - 15);
    ch.g.stroke();
  }
}
// ---------------------------------------------------------------- robot details
let selection = null;
function pickRobot(q, x, y) {
  let best = -1, bestD = (radius + 4) ** 2;
  for (let r = 0; r < q.R; r++) {
    const d = (q.pos[2 * r] - x) ** 2 + (q.pos[2 * r + 1] - y) ** 2;
    if (d <= bestD) { best = r; bestD = d; }
  }
  select(q.p, best);
}
function select(p, r) {
  for (const q of panels) q.selected = -1;
  panels[p].selected = r;
  selection = r >= 0 ? { p, r } : null;
  render();
}
function describeNode(n) {
  const role = ["aisle", "storage", "station", "highway"][map.node_role[n]];
  return `node ${n} (${role}${map.node_sector[n] >= 0 ? ", sector " + map.node_sector[n] : ""})`;
}
function showInfo() {
  const q = panels[selection.p], r = selection.r, a = q.a, k = stepAt(q, clock);
  const state = a.robot_state[k * q.R + r], target = a.robot_target[k * q.R + r];
  const task = a.robot_task[k * q.R + r];
  const lines = [`${names[q.p]}: robot ${r}, ${STATE_NAMES[state]}` +
    (target >= 0 ? `, heading to ${describeNode(target)}` : "") +
    (task >= 0 ? `, task ${task} (published ${fmt(a.task_publish_s[task])})` : "")];
  const leg = robotPosition(q, r, clock, tmp);
  lines.push("history (latest last):");
  for (let i = Math.max(q.legLo[r], leg - 9); i <= leg && i >= 0; i++) {
    let outcome = "";
    if (a.leg_kind[i] === 1) outcome = a.leg_misled[i] ? " misguided" : " guided";
    lines.push(`  ${fmt(a.leg_start_s[i])}-${fmt(a.leg_end_s[i])} ${KIND_NAMES[a.leg_kind[i]]}` +
      ` ${a.leg_distance_m[i].toFixed(1)} m to ${describeNode(a.leg_goal[i])}${outcome}`);
  }
  document.getElementById("info").textContent = lines.join("\n");
}
// ---------------------------------------------------------------- controls
function setTime(t) { clock = Math.max(0, Math.min(endS, t)); render(); }
function setStep(k) { setTime(longest.a.step_s[Math.max(0, Math.min(longest.S - 1, k))]); }
function tick(now) {
  if (!playing) return;
  if (lastReal !== null) clock = Math.min(endS, clock + ((now - lastReal) / 1000) * speed);
  lastReal = now;
  render();
  if (clock >= endS) { pause(); return; }
  requestAnimationFrame(tick);
}
function play() {
  if (playing) return;
  if (clock >= endS) clock = 0;
  playing = true; lastReal = null;
  document.getElementById("play").textContent = "pause";
  requestAnimationFrame(tick);
}
function pause() { playing = false; document.getElementById("play").textContent = "play"; }
document.getElementById("play").addEventListener("click", () => (playing ? pause() : play()));
document.getElementById("speed").addEventListener("change", (e) => { speed = +e.target.value; });
document.getElementById("shade").addEventListener("change", (e) => {
  shade = e.target.value; render();
});
scrub.addEventListener("input", () => setStep(+scrub.value));
document.addEventListener("keydown", (e) => {
  if (e.target && e.target.tagName === "SELECT") return;
  const jump = e.shiftKey ? 60 : 1;
  if (e.key === " ") { e.preventDefault(); if (playing) pause(); else play(); }
  else if (e.key === "ArrowRight") { e.preventDefault(); setStep(stepAt(longest, clock) + jump); }
  else if (e.key === "ArrowLeft") { e.preventDefault(); setStep(stepAt(longest, clock) - jump); }
  else if (e.key === "Home") setTime(0);
  else if (e.key === "End") setTime(endS);
});
function benchmark(ms) {
  return new Promise((resolve) => {
    frameMs.length = 0;
    let frames = 0, first = null;
    const count = (now) => {
      if (first === null) first = now;
      frames++;
      if (now - first < ms) requestAnimationFrame(count);
      else {
        const mean = frameMs.reduce((s, v) => s + v, 0) / Math.max(1, frameMs.length);
        resolve({ fps: (1000 * (frames - 1)) / (now - first), meanDrawMs: mean,
          maxDrawMs: Math.max(0, ...frameMs), frames });
      }
    };
    play();
    requestAnimationFrame(count);
  });
}
window.replay = {
  panelCount: () => panels.length,
  robotCount: (p) => panels[p].drawn,
  blockedCount: (p) => panels[p].blocked,
  recordedRobots: (p) => panels[p].R,
  time: () => clock, setTime, setStep, play, pause, playing: () => playing,
  step: (p) => panels[p].step,
  worldToPixel: (p, x, y) => [wx(x), wy(y)],
  robotPixel: (p, r) => [panels[p].pos[2 * r], panels[p].pos[2 * r + 1]],
  stateColour: (s) => STATE_COLOURS[s], radius: () => radius,
  select, benchmark, setSpeed: (v) => { speed = v; },
};
render();
document.body.dataset.ready = "true";
</script></body></html>
"""
