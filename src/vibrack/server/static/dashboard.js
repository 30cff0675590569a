// vibrack dashboard: the block plan, machines, alarms and the operator panel, kept live
// from the server's Server-Sent Events (/api/v1/events). Plain DOM + Plotly, no build step.
"use strict";

const STATUS_COLOURS = [
  [0.0, "#ffffff"], [0.2, "#ffffff"],   // -1 outside the block
  [0.2, "#d9d9d9"], [0.4, "#d9d9d9"],   // 0 missed
  [0.4, "#f4a259"], [0.6, "#f4a259"],   // 1 under
  [0.6, "#5bb974"], [0.8, "#5bb974"],   // 2 ok
  [0.8, "#8e44ad"], [1.0, "#8e44ad"],   // 3 over
];
const MARKER = { ok: "circle", short: "triangle-up", long: "triangle-down", shallow: "square" };
const KPI_LABELS = {
  covered_pct: ["area covered", (v) => v.toFixed(1) + " %"],
  missed_m2: ["missed", (v) => v.toFixed(1) + " m²"],
  under_m2: ["under-vibrated", (v) => v.toFixed(1) + " m²"],
  over_cells: ["over-vibrated cells", (v) => String(v)],
  insertions: ["insertions", (v) => String(v)],
  dwell_in_window_pct: ["dwell in window", (v) => v.toFixed(0) + " %"],
  deep_enough_pct: ["deep enough", (v) => v.toFixed(0) + " %"],
  spacing_ok_pct: ["spacing ≤ 1.5 R", (v) => v.toFixed(0) + " %"],
};

const state = { siteTz: "UTC", block: null, insertions: [], machines: {}, angles: {}, operator: null, opMachine: null };
const $ = (id) => document.getElementById(id);

async function api(path, options = {}) {
  const r = await fetch(path, { credentials: "same-origin", ...options });
  if (!r.ok) {
    let detail = r.statusText;
    try { detail = (await r.json()).detail || detail; } catch (_) { /* not JSON */ }
    throw new Error(`${r.status}: ${detail}`);
  }
  return r.json();
}

function el(tag, text, cls) {
  const e = document.createElement(tag);
  if (text !== undefined) e.textContent = text;
  if (cls) e.className = cls;
  return e;
}

function deg(v) { return v === null || v === undefined ? "–" : `${v.toFixed(1)}°`; }
// the site's clock (vibrack serve --site-tz), not the browser's
function clock(t_s) { return new Date(t_s * 1000).toLocaleTimeString(undefined, { timeZone: state.siteTz }); }
function ago(s) { return s < 90 ? `${Math.round(s)} s ago` : s < 5400 ? `${Math.round(s / 60)} min ago` : `${(s / 3600).toFixed(1)} h ago`; }

// ------------------------------------------------------------------ plan map
let rasterTimer = null, refetchRaster = false;
// refetch: the raster changed (an insertion); otherwise only the rods moved (telemetry)
async function drawPlan(refetch = true) {
  if (!state.block) return;
  if (refetch || !state.cov || state.cov.block_id !== state.block) {
    state.cov = await api(`/api/v1/blocks/${encodeURIComponent(state.block)}/coverage?raster=true&max_side=300`);
  }
  const cov = state.cov;
  const [x0, y0] = cov.origin_m, d = cov.raster_cell_m;
  const outline = cov.outline_xy_m.concat([cov.outline_xy_m[0]]);
  const traces = [
    { type: "heatmap", z: cov.status, x0: x0 + d / 2, dx: d, y0: y0 + d / 2, dy: d, zmin: -1, zmax: 3,
      colorscale: STATUS_COLOURS, showscale: false, hoverinfo: "skip" },
    { type: "scatter", mode: "lines", x: outline.map((p) => p[0]), y: outline.map((p) => p[1]),
      line: { color: "#23303d", width: 2 }, name: "block", hoverinfo: "skip" },
  ];
  for (const status of Object.keys(MARKER)) {
    const ins = state.insertions.filter((i) => i.status === status);
    if (!ins.length) continue;
    traces.push({ type: "scatter", mode: "markers", name: `insertions ${status}`,
      x: ins.map((i) => centre(i.rods_xy_m)[0]), y: ins.map((i) => centre(i.rods_xy_m)[1]),
      text: ins.map((i) => `${i.machine} ${clock(i.end_s)} dwell ${i.dwell_s.toFixed(0)} s`),
      marker: { symbol: MARKER[status], size: 7, color: status === "ok" ? "#1b5e20" : "#c0392b" } });
  }
  const now = Object.values(state.machines).filter((m) => m.rods_xy_m && m.rods_xy_m.length);
  if (now.length) {
    traces.push({ type: "scatter", mode: "markers", name: "rods now",
      x: now.flatMap((m) => m.rods_xy_m.map((p) => p[0])), y: now.flatMap((m) => m.rods_xy_m.map((p) => p[1])),
      marker: { symbol: "cross-thin-open", size: 10, color: "#000" }, hoverinfo: "skip" });
  }
  // the map is the block's grid, always: a stray insertion is listed, not zoomed out to
  const [rows, cols] = cov.shape, x1 = x0 + cols * cov.cell_m, y1 = y0 + rows * cov.cell_m;
  Plotly.react("plan-map", traces, {
    margin: { l: 40, r: 10, t: 10, b: 30 }, showlegend: false,
    xaxis: { title: "x m", range: [x0, x1] }, yaxis: { title: "y m", range: [y0, y1], scaleanchor: "x" },
  }, { displaylogo: false, responsive: true });
  showOffMap(state.insertions.filter((i) => {
    const [x, y] = centre(i.rods_xy_m);
    return i.status === "flagged" || x < x0 || x > x1 || y < y0 || y > y1;
  }));
  showKpis(cov.kpis);
}
function showOffMap(off) {
  const list = $("off-map");
  list.replaceChildren(...off.map((i) => {
    const [x, y] = centre(i.rods_xy_m);
    return el("li", `${clock(i.end_s)} · ${i.machine} · (${x.toFixed(1)}, ${y.toFixed(1)}) m · ${i.flag || "outside the map"}`);
  }));
  $("off-map-box").hidden = off.length === 0;
}
function schedulePlan(refetch = true) {
  refetchRaster = refetchRaster || refetch;
  if (!rasterTimer) {
    rasterTimer = setTimeout(() => { rasterTimer = null; const r = refetchRaster; refetchRaster = false; drawPlan(r); }, 500);
  }
}
function centre(rods) {
  const n = rods.length;
  return [rods.reduce((s, p) => s + p[0], 0) / n, rods.reduce((s, p) => s + p[1], 0) / n];
}

function showKpis(k) {
  const dl = $("kpis");
  dl.replaceChildren();
  for (const [key, [label, fmt]] of Object.entries(KPI_LABELS)) {
    dl.append(el("dt", label), el("dd", k[key] === null || k[key] === undefined ? "–" : fmt(k[key])));
  }
}

// ---------------------------------------------------------------- insertions
function addInsertionRow(i) {
  const tr = el("tr");
  tr.dataset.id = i.message_id;
  tr.append(el("td", clock(i.end_s)), el("td", i.machine), el("td", i.dwell_s.toFixed(1)),
    el("td", i.rack_angle_deg === null || i.rack_angle_deg === undefined ? "–" : i.rack_angle_deg.toFixed(1)),
    el("td", i.status, `status-${i.status}`));
  $("insertions").tBodies[0].prepend(tr);
  $("insertion-count").textContent = String(state.insertions.length);
}

async function loadBlock(blockId) {
  state.block = blockId;
  state.insertions = await api(`/api/v1/blocks/${encodeURIComponent(blockId)}/insertions`);
  $("insertions").tBodies[0].replaceChildren();
  state.insertions.forEach(addInsertionRow);
  $("insertion-count").textContent = String(state.insertions.length);
  await drawPlan();
  const alarms = await api(`/api/v1/alarms?block_id=${encodeURIComponent(blockId)}`);
  $("alarms").replaceChildren();
  alarms.forEach(addAlarm);
}

// -------------------------------------------------------------------- alarms
function addAlarm(a) {
  const li = el("li", `${clock(a.t_s)} · ${a.kind} · ${a.message}`, a.ack_by ? "acked" : "");
  li.id = `alarm-${a.id}`;
  if (a.ack_by) li.append(el("small", ` (acknowledged by ${a.ack_by})`));
  else if (state.canWrite) {
    const b = el("button", "acknowledge");
    b.onclick = () => api(`/api/v1/alarms/${a.id}/ack`, { method: "POST" }).catch((e) => alert(e.message));
    li.append(b);
  }
  $("alarms").prepend(li);
  $("alarm-count").textContent = String($("alarms").querySelectorAll("li:not(.acked)").length);
}

// ------------------------------------------------------------------ machines
// t: a telemetry message (live: online now) or a /api/v1/machines row (online, age_s)
function showMachine(t, addPoint = true) {
  if (t.online === undefined) { t.online = true; t.age_s = 0; }
  state.machines[t.machine] = t;
  const rows = $("machines").tBodies[0];
  let tr = rows.querySelector(`tr[data-machine="${CSS.escape(t.machine)}"]`);
  if (!tr) {
    tr = el("tr");
    tr.dataset.machine = t.machine;
    for (let k = 0; k < 6; k++) tr.append(el("td"));
    tr.onclick = () => selectOperated(t.machine);
    rows.append(tr);
  }
  const cells = tr.children;
  cells[0].textContent = t.machine + (t.simulated ? " (sim)" : "");
  tr.classList.toggle("offline", !t.online);
  // an offline machine's last fix and angle are history: say offline, not "fixed"
  cells[1].textContent = !t.online ? "offline" : t.gnss_fix === 4 ? "fixed" : `fix ${t.gnss_fix}`;
  cells[1].className = t.online && t.gnss_fix === 4 ? "status-ok" : "status-shallow";
  cells[2].textContent = t.rack_angle_deg === null ? "–" : `${t.rack_angle_deg.toFixed(1)}°`;
  cells[3].textContent = t.angle_quality === null ? "" : t.angle_quality.toFixed(1);
  cells[4].textContent = t.phase || "";
  cells[5].textContent = `${clock(t.t_s)} (${ago(t.age_s)})`;
  if (addPoint) addAngle(t.machine, t.t_s, t.rack_angle_deg);
  if (t.simulated && !state.opMachine) selectOperated(t.machine);
  if (state.opMachine === t.machine) showSensors(t);
}

function addAngle(machine, t_s, angle) {
  const series = (state.angles[machine] = state.angles[machine] || { x: [], y: [] });
  series.x.push(new Date(t_s * 1000));
  series.y.push(angle);
  if (series.x.length > 1200) { series.x.shift(); series.y.shift(); }
}

let angleTimer = null;
function drawAngles() {
  // markers too: a machine with one second so far is a point, not an empty line
  const traces = Object.entries(state.angles).map(([name, s]) => ({ type: "scatter", mode: "lines+markers",
    marker: { size: 4 }, name, x: s.x, y: s.y }));
  Plotly.react("angle-chart", traces, { margin: { l: 40, r: 10, t: 10, b: 30 }, yaxis: { title: "θ °", range: [-90, 90] } },
    { displaylogo: false, responsive: true });
}

// ------------------------------------------------------------ operator panel
function selectOperated(machine) {
  const t = state.machines[machine];
  if (!t || !t.simulated) return;
  state.opMachine = machine;
  $("operator-panel").hidden = false;
  $("op-machine").textContent = machine;
  showSensors(t);
}

function showSensors(t) {
  const dl = $("sensors");
  dl.replaceChildren();
  const rows = [["phase", t.phase || "–"], ["GNSS fix", String(t.gnss_fix)],
    ["heading", deg(t.heading_deg)], ["boom inclinometer", deg(t.boom_deg)],
    ["stick inclinometer", deg(t.stick_deg)],
    ["rack angle (camera)", t.rack_angle_deg === null ? "–" : `${t.rack_angle_deg.toFixed(1)}°`],
    ["rod depth (laser)", t.depth_m === null ? "–" : `${t.depth_m.toFixed(2)} m`]];
  for (const [k, v] of rows) dl.append(el("dt", k), el("dd", v));
  $("camera").src = `/api/v1/machines/${encodeURIComponent(t.machine)}/camera.jpg?t=${t.t_s}`;
}

async function command(body) {
  try {
    const r = await api(`/api/v1/machines/${encodeURIComponent(state.opMachine)}/commands`, {
      method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
    $("cmd-status").textContent = `command ${r.id} sent`;
  } catch (e) { $("cmd-status").textContent = e.message; }
}

// -------------------------------------------------------------------- login
// who is logged in; reading needs a login unless the site serves it openly (--public-read)
async function showLogin() {
  const me = await api("/api/v1/me");
  state.operator = me.operator;
  state.canRead = me.public_read || !!me.operator;
  state.canWrite = me.role === "operator" || me.role === "admin";
  $("login").hidden = !!state.operator;
  $("who").hidden = !state.operator;
  $("who-name").textContent = state.operator ? `${me.role} ${state.operator}` : "";
  $("live").textContent = state.canRead ? $("live").textContent : "log in to see the site";
  if (state.canRead && !state.loaded) await loadSite();
  else if (state.block) loadBlock(state.block);
}

// ---------------------------------------------------------------------- live
function connect() {
  const es = new EventSource("/api/v1/events");
  es.onopen = () => { $("live").textContent = "live"; $("live").className = "badge on"; };
  es.onerror = () => { $("live").textContent = "reconnecting…"; $("live").className = "badge off"; };
  es.addEventListener("insertion", (ev) => {
    const i = JSON.parse(ev.data);
    if (i.block_id !== state.block) return;
    state.insertions.push(i);
    addInsertionRow(i);
    if (i.kpis) showKpis(i.kpis);  // throttled by the server; the plan redraw brings them
    schedulePlan();
  });
  es.addEventListener("telemetry", (ev) => {
    showMachine(JSON.parse(ev.data));
    if (!angleTimer) angleTimer = setTimeout(() => { angleTimer = null; drawAngles(); schedulePlan(false); }, 1000);
  });
  es.addEventListener("alarm", (ev) => { const a = JSON.parse(ev.data); if (a.block_id === state.block) addAlarm(a); });
  es.addEventListener("alarm_ack", () => state.block && loadBlock(state.block));
}

async function main() {
  $("login").onsubmit = async (e) => {
    e.preventDefault();
    try {
      await api("/api/v1/login", { method: "POST", headers: { "Content-Type": "application/json" },
        body: JSON.stringify({ name: $("login-name").value, password: $("login-password").value }) });
      $("login-password").value = "";
    } catch (err) { alert(err.message); }
    showLogin();
  };
  $("logout").onclick = async () => { await api("/api/v1/logout", { method: "POST" }); showLogin(); };
  $("goto").onsubmit = (e) => {
    e.preventDefault();
    command({ action: "goto", x_m: +$("goto-x").value, y_m: +$("goto-y").value,
      angle_deg: +$("goto-angle").value, dwell_s: +$("goto-dwell").value });
  };
  $("cycle").onclick = () => command({ action: "cycle", dwell_s: +$("goto-dwell").value,
    angle_deg: +$("goto-angle").value });
  try {
    state.siteTz = (await api("/api/health")).site_tz || "UTC";
    $("site-tz").textContent = state.siteTz;
  } catch (err) { console.warn(err.message); }
  await showLogin();  // loads the site once it may be read
}

async function loadSite() {
  state.loaded = true;
  const blocks = await api("/api/v1/blocks");
  for (const b of blocks) $("block").append(new Option(`${b.name} (${b.id})`, b.id));
  $("block").onchange = () => loadBlock($("block").value);
  let history = {};  // the chart's last minutes; without them the live feed still runs
  try { history = await api("/api/v1/angles?minutes=10"); } catch (err) { console.warn(err.message); }
  for (const [machine, points] of Object.entries(history)) for (const [t, a] of points) addAngle(machine, t, a);
  for (const t of await api("/api/v1/machines")) showMachine(t, !history[t.machine]);
  drawAngles();
  // ages and offline machines, also when nothing arrives
  setInterval(async () => { for (const t of await api("/api/v1/machines")) showMachine(t, false); }, 5000);
  if (blocks.length) await loadBlock(blocks[0].id);
  connect();
}
main();
