// Gear monitor dashboard: one WebSocket, fleet tiles, the selected gearbox's charts (uPlot).
// Messages are applied once per animation frame; `window.dash` exposes counters for the tests.
"use strict";

const INDICATOR_LABELS = {max_value: "max", min_value: "min", peak: "peak", rms: "RMS",
  variance: "variance", kurtosis: "kurtosis", crest_factor: "crest factor", fm4: "FM4", na4: "NA4"};
const COLOURS = ["#1565c0", "#2e7d32", "#6a1b9a", "#ef6c00", "#00838f", "#ad1457", "#4e342e",
  "#9e9d24", "#37474f"];
const SIM_FIELDS = [["speed_rpm", "speed", "rpm"], ["torque_Nm", "torque", "N m"],
  ["crack_depth_mm", "true crack", "mm"]];

const dash = window.dash = {
  frames: 0, messages: 0, updates: 0, details: 0, alarms: [], tileStates: [], lastFleet: null,
  lastDetail: null,
};
let socket = null;
let selected = decodeURIComponent(location.hash.slice(1)) || null;
let lastViewSentMs = 0;
let pendingFleet = null, pendingDetail = null;
let history = [];           // z-score windows of the selected gearbox: {t, z, score, seq}
let lastSeq = 0;
let thresholds = [5, 10];
const charts = {};

function fmt(value, digits = 6) {
  if (value === null || value === undefined || value === "") return "–";
  const number = Number(value);
  return Number.isFinite(number) ? String(Number(number.toPrecision(digits))) : String(value);
}

// Arrays arrive as base64 float32 (see reduction.packed); NaN becomes a gap (null) for uPlot.
function unpack(text) {
  if (text === null || text === undefined) return null;
  const binary = atob(text);
  const bytes = new Uint8Array(binary.length);
  for (let i = 0; i < binary.length; i++) bytes[i] = binary.charCodeAt(i);
  return Array.from(new Float32Array(bytes.buffer), (v) => (Number.isFinite(v) ? v : null));
}

function el(tag, attrs = {}, text) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

// --- connection --------------------------------------------------------------------------------
function connect() {
  socket = new WebSocket(`ws://${location.host}/ws`);
  const status = document.getElementById("connection");
  socket.onopen = () => { status.textContent = "live"; status.dataset.state = "open"; sendView(); };
  socket.onclose = () => {
    status.textContent = "disconnected, retrying"; status.dataset.state = "closed";
    setTimeout(connect, 1000);
  };
  socket.onmessage = (event) => {
    dash.messages += 1;
    const message = JSON.parse(event.data);
    if (message.type === "fleet") { pendingFleet = message; dash.lastFleet = message; }
    else if (message.type === "detail") { if (message.gearbox === selected) pendingDetail = message; }
    else if (message.type === "alarm") onAlarm(message);
  };
}

function sendView() {
  if (socket && socket.readyState === WebSocket.OPEN) {
    socket.send(JSON.stringify({view: selected}));
    lastViewSentMs = performance.now();
  }
}

function select(name) {
  if (name === selected) return;
  selected = name; history = []; lastSeq = 0; pendingDetail = null; dash.lastDetail = null;
  location.hash = name ? encodeURIComponent(name) : "";
  sendView();
}

window.addEventListener("hashchange", () => select(decodeURIComponent(location.hash.slice(1)) || null));

function onAlarm(message) {
  // Tiles change colour with the fleet message pushed right after; the log row appears now.
  dash.alarms.push({gearbox: message.gearbox, state: message.state, level: message.level,
    transition_time_s: message.transition_time_s, received_wall_s: message.received_wall_s,
    server_wall_s: message.server_wall_s, shown_wall_s: Date.now() / 1000});
}

// --- fleet tiles -------------------------------------------------------------------------------
function renderFleet(message) {
  thresholds = message.thresholds;
  const fleet = document.getElementById("fleet");
  document.getElementById("no-gearbox").hidden = message.gearboxes.length > 0;
  for (const g of message.gearboxes) {
    let tile = fleet.querySelector(`.tile[data-gearbox="${CSS.escape(g.name)}"]`);
    if (!tile) {
      tile = el("div", {class: "tile", "data-gearbox": g.name, role: "button", tabindex: "0"});
      tile.append(el("h3", {}, ""), el("dl"));
      tile.querySelector("h3").append(el("span", {"data-field": "name"}, g.name),
                                      el("span", {class: "badge", "data-field": "state"}));
      const rows = [["severity", "severity"], ["score", "score"], ["fired", "fired"],
        ...SIM_FIELDS.map(([key, label]) => [key, label]), ["data_rate_hz", "data rate"],
        ["windows", "windows"]];
      for (const [key, label] of rows) {
        tile.querySelector("dl").append(el("dt", {}, label), el("dd", {"data-field": key}));
      }
      tile.addEventListener("click", () => select(g.name));
      fleet.append(tile);
    }
    const state = g.stale ? "stale" : (g.alarm_state || g.monitor_state || "waiting");
    if (tile.dataset.state !== state) {
      dash.tileStates.push({gearbox: g.name, state, shown_wall_s: Date.now() / 1000});
    }
    tile.dataset.state = state;
    tile.classList.toggle("selected", g.name === selected);
    const set = (key, text) => { tile.querySelector(`[data-field="${key}"]`).textContent = text; };
    set("state", g.stale ? "STALE" : state.toUpperCase());
    set("severity", g.severity ?? "–");
    set("score", g.score ?? "–");
    set("fired", g.fired || "none");
    for (const [key, , unit] of SIM_FIELDS) {
      set(key, g.sim[key] !== undefined ? `${g.sim[key]} ${unit}` : "–");
    }
    set("data_rate_hz", g.data_rate_hz === null ? "–" : `${fmt(g.data_rate_hz, 4)} S/s`);
    set("windows", String(g.windows));
  }
  if (selected && !dash.lastDetail && performance.now() - lastViewSentMs > 1000 &&
      message.gearboxes.some((g) => g.name === selected)) sendView();
}

// --- charts ------------------------------------------------------------------------------------
function chartWidth(id) { return Math.max(300, document.getElementById(id).clientWidth); }

function makeChart(id, options, data) {
  const target = document.getElementById(id);
  const chart = new uPlot({width: chartWidth(id), height: 200, legend: {show: true}, ...options},
                          data, target);
  charts[id] = chart;
  return chart;
}

function verticalLines(u, frequencies, colour, dash_) {
  const ctx = u.ctx, top = u.bbox.top, bottom = u.bbox.top + u.bbox.height;
  const [lo, hi] = [u.scales.x.min, u.scales.x.max];
  ctx.save(); ctx.strokeStyle = colour; ctx.lineWidth = 1; ctx.setLineDash(dash_);
  ctx.beginPath();
  for (const f of frequencies) {
    if (f < lo || f > hi) continue;
    const x = Math.round(u.valToPos(f, "x", true)) + 0.5;
    ctx.moveTo(x, top); ctx.lineTo(x, bottom);
  }
  ctx.stroke(); ctx.restore();
}

let spectrumMarks = {harmonics: [], sidebands: []};

function ensureCharts(detail) {
  if (charts["chart-wave"]) return;
  makeChart("chart-wave", {
    scales: {x: {time: false}},
    axes: [{label: "time before now, s"}, {label: detail.channel}],
    series: [{label: "t"}, {label: "min", stroke: "#1565c0"}, {label: "max", stroke: "#1565c0"}],
    bands: [{series: [2, 1], fill: "rgba(21,101,192,0.3)"}],
  }, [[], [], []]);
  makeChart("chart-spectrum", {
    scales: {x: {time: false}, y: {distr: 3}},
    axes: [{label: "frequency, Hz"}, {label: "amplitude"}],
    series: [{label: "f"}, {label: "amplitude", stroke: "#37474f", width: 1}],
    hooks: {draw: [(u) => { verticalLines(u, spectrumMarks.harmonics, "rgba(198,40,40,0.8)", []);
                            verticalLines(u, spectrumMarks.sidebands, "rgba(239,108,0,0.6)", [4, 4]); }]},
  }, [[], []]);
  makeChart("chart-sync", {
    scales: {x: {time: false}},
    axes: [{label: "pinion angle, deg"}, {label: detail.channel}],
    series: [{label: "angle"}, {label: "average", stroke: "#c62828"}, {label: "baseline", stroke: "#1565c0"}],
  }, [[], [], []]);
  makeChart("chart-residual", {
    scales: {x: {time: false}},
    axes: [{label: "pinion angle, deg"}, {label: "residual"}],
    series: [{label: "angle"}, {label: "residual", stroke: "#6a1b9a"}],
  }, [[], []]);
  makeChart("chart-z", {
    scales: {x: {time: false}, y: {distr: 3}},
    axes: [{label: "window end, s before the latest window"}, {label: "|z|"}],
    series: [{label: "t"}, ...detail.indicator_names.map((name, i) =>
      ({label: INDICATOR_LABELS[name] || name, stroke: COLOURS[i % COLOURS.length], width: 1}))],
    hooks: {draw: [(u) => {
      const ctx = u.ctx, left = u.bbox.left, right = u.bbox.left + u.bbox.width;
      ctx.save(); ctx.setLineDash([6, 4]);
      thresholds.forEach((k, i) => {
        if (k < u.scales.y.min || k > u.scales.y.max) return;
        const y = Math.round(u.valToPos(k, "y", true)) + 0.5;
        ctx.strokeStyle = i === 0 ? "#ef6c00" : "#c62828";
        ctx.beginPath(); ctx.moveTo(left, y); ctx.lineTo(right, y); ctx.stroke();
      });
      ctx.restore();
    }]},
  }, [[], ...detail.indicator_names.map(() => [])]);
}

function positive(values, floor) {
  return values.map((v) => (v === null ? null : Math.max(Math.abs(v), floor)));
}

function renderDetail(d) {
  document.getElementById("detail").hidden = false;
  document.getElementById("detail-name").textContent = d.gearbox;
  document.getElementById("detail-channel").textContent = d.channel;
  ensureCharts(d);
  const text = (id, value) => { document.getElementById(id).textContent = value; };
  const w = d.waveform, s = d.spectrum, y = d.synchronous;
  text("wave-highest", fmt(w.highest)); text("wave-lowest", fmt(w.lowest)); text("wave-rms", fmt(w.rms));
  text("spec-peak-hz", fmt(s.peak_hz)); text("spec-peak-amp", fmt(s.peak_amplitude));
  text("shaft-hz", fmt(s.shaft_hz, 5)); text("mesh-hz", fmt(s.mesh_hz, 5));
  text("sync-revs", String(y.revolutions));
  text("baseline-progress", `${y.baseline_progress[0]}/${y.baseline_progress[1]}`);
  text("residual-peak", fmt(y.residual_peak));

  const lows = unpack(w.min), highs = unpack(w.max), amplitude = unpack(s.amplitude);
  const columns = lows.length, step = columns ? w.seconds / columns : 0;
  const times = Array.from({length: columns}, (_, i) => -w.seconds + (i + 0.5) * step);
  charts["chart-wave"].setData([times, lows, highs]);
  spectrumMarks = {harmonics: s.harmonics_hz, sidebands: s.sidebands_hz};
  const peak = amplitude.reduce((a, v) => (v !== null && v > a ? v : a), 1e-30);
  charts["chart-spectrum"].setData([amplitude.map((_, i) => i * s.bin_hz),
                                    positive(amplitude, peak * 1e-6)]);
  const angles = Array.from({length: y.points}, (_, i) => (360 * i) / y.points);
  const none = angles.map(() => null);
  charts["chart-sync"].setData([angles, unpack(y.average) || none, unpack(y.baseline) || none]);
  charts["chart-residual"].setData([angles, unpack(y.residual) || none]);

  for (const h of d.history) {
    if (h.seq <= lastSeq) continue;
    if (history.length && h.t < history[history.length - 1].t) history = [];   // a new run
    history.push(h); lastSeq = h.seq;
  }
  const since = history.length ? history[history.length - 1].t - 300 : 0;
  while (history.length && history[0].t < since) history.shift();
  const latest = history.length ? history[history.length - 1].t : 0;
  charts["chart-z"].setData([history.map((h) => h.t - latest),
    ...d.indicator_names.map((_, i) => positive(history.map((h) => h.z[i]), 1e-2))]);

  renderIndicators(d);
  renderAlarmLog(d.alarm_log);
}

function renderIndicators(d) {
  const body = document.querySelector("#indicators tbody");
  const ind = d.indicators;
  const values = ind ? ind.values : {};
  document.getElementById("ind-stamp").textContent = ind ? `t = ${ind.stamp_s.toFixed(3)} s` : "(none yet)";
  document.getElementById("ind-score").textContent = values.score ?? "–";
  document.getElementById("ind-severity").textContent = values.severity ?? "–";
  document.getElementById("ind-fired").textContent = values.fired || "none";
  if (body.children.length !== d.indicator_names.length) {
    body.replaceChildren(...d.indicator_names.map((name) => {
      const row = el("tr", {"data-indicator": name});
      row.append(el("td", {}, INDICATOR_LABELS[name] || name), el("td", {class: "value"}),
                 el("td", {class: "z"}));
      return row;
    }));
  }
  for (const row of body.children) {
    const name = row.dataset.indicator;
    row.querySelector(".value").textContent = values[name] ?? "–";
    row.querySelector(".z").textContent = values[`${name}_z`] ?? "–";
  }
}

function renderAlarmLog(log) {
  const body = document.querySelector("#alarm-log tbody");
  const rows = log.slice().reverse().map((entry) => {
    const row = el("tr", {class: `level-${entry.level}`});
    const received = new Date(entry.received_wall_s * 1000).toLocaleTimeString();
    row.append(el("td", {}, entry.transition_time_s), el("td", {}, received),
               el("td", {class: "state"}, entry.state), el("td", {}, entry.message));
    return row;
  });
  body.replaceChildren(...rows);
}

// --- frame loop --------------------------------------------------------------------------------
let updatesThisSecond = 0, secondStart = performance.now();
function frame(now) {
  dash.frames += 1;
  if (pendingFleet) { renderFleet(pendingFleet); pendingFleet = null; dash.updates += 1; updatesThisSecond += 1; }
  if (pendingDetail) {
    const d = pendingDetail; pendingDetail = null;
    renderDetail(d); dash.lastDetail = d; dash.details += 1;
  }
  if (now - secondStart >= 1000) {
    document.getElementById("update-rate").textContent = String(updatesThisSecond);
    updatesThisSecond = 0; secondStart = now;
  }
  requestAnimationFrame(frame);
}

window.addEventListener("resize", () => {
  for (const [id, chart] of Object.entries(charts)) chart.setSize({width: chartWidth(id), height: 200});
});
connect();
requestAnimationFrame(frame);
