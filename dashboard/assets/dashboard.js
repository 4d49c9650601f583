// The sitl-observer dashboard: one uPlot chart per panel, fed by the /live WebSocket.
// Each tick carries, per channel, the minimum, maximum and last residual since the previous
// tick; the charts draw the last value as a line and the minimum-maximum as a shaded band.
"use strict";

const COLORS = ["#1565c0", "#c62828", "#2e7d32", "#6a1b9a", "#ef6c00", "#00838f", "#4e342e", "#ad1457"];
const ALARM_FILL = "rgba(229, 57, 53, 0.18)";
const CHART_HEIGHT = 210; // px: a plot area of about 130 px under the time axis
const KEEP_S = 300; // physics seconds kept in the page, whatever the window shown
const DRAW_MS = 100; // the plots are redrawn at most 10 times a second: on a machine the page
                     // shares with SITL, the browser's drawing is what costs

const state = {
  hello: null,
  vehicles: [],
  seq: 0,
  helloSeq: 0,      // the hello's alarm log holds the events of the ticks up to this one
  t: [],            // tick end times, s
  lo: [], hi: [], last: [], // per channel index, arrays parallel to t
  alarms: [],       // {class, raised_s, cleared_s}
  latestT: null,
  paused: false,
  windowS: 60,
  charts: [],       // {panel, chart, channels: [indices]}
  dirty: false,
  drawn: 0,         // when the plots were last drawn, ms
  recent: [],       // per channel: [[t, lo, hi, last]] over the last second
};

const $ = (id) => document.getElementById(id);

function fmt(v) {
  if (v === null || v === undefined || !Number.isFinite(v)) return "-";
  const a = Math.abs(v);
  return a !== 0 && (a < 1e-3 || a >= 1e4) ? v.toExponential(3) : v.toPrecision(4);
}

function setBadge(kind, text) {
  const b = $("liveness");
  b.className = "badge " + kind;
  b.textContent = text;
}

function reset() {
  state.t = [];
  const n = state.hello ? state.hello.channels.length : 0;
  state.lo = Array.from({ length: n }, () => []);
  state.hi = Array.from({ length: n }, () => []);
  state.last = Array.from({ length: n }, () => []);
  state.recent = Array.from({ length: n }, () => []);
  state.latestT = null;
  state.dirty = true;
}

function build(hello) {
  state.hello = hello;
  state.seq = 0;
  state.helloSeq = hello.seq;
  state.alarms = hello.alarms.slice();
  reset();
  $("instance").textContent = "instance " + hello.instance;
  showVehicles();
  const panels = $("panels");
  state.charts.forEach((c) => c.chart.destroy());
  panels.innerHTML = "";
  state.charts = [];
  for (const panel of hello.panels) {
    const channels = hello.channels.map((c, i) => [c, i]).filter(([c]) => c.panel === panel);
    if (channels.length === 0) continue;
    const div = document.createElement("div");
    div.className = "panel";
    div.id = "panel-" + panel;
    const units = [...new Set(channels.map(([c]) => c.unit))].join(", ");
    div.innerHTML = `<h3>${panel} residuals (${units})</h3><div class="keys"></div>`;
    const keys = div.querySelector(".keys");
    channels.forEach(([c], k) => {
      const s = document.createElement("span");
      s.style.color = COLORS[k % COLORS.length];
      s.textContent = "\u25a0 " + c.name;
      keys.appendChild(s);
    });
    panels.appendChild(div);
    state.charts.push(makeChart(div, panel, channels));
  }
  const body = $("channels").querySelector("tbody");
  body.innerHTML = "";
  hello.channels.forEach((c) => {
    const tr = document.createElement("tr");
    tr.dataset.channel = c.name;
    const band = c.band ? `${fmt(c.band[0])} to ${fmt(c.band[1])}` : "not calibrated";
    tr.innerHTML = `<td>${c.name} <small>${c.unit}</small></td><td class="last">-</td><td class="min">-</td><td class="max">-</td><td class="band">${band}</td>`;
    body.appendChild(tr);
  });
  renderAlarmLog();
}

function makeChart(div, panel, channels) {
  const series = [{}];
  const bands = [];
  channels.forEach(([c], k) => {
    const color = COLORS[k % COLORS.length];
    series.push({ label: c.name, stroke: color, width: 1.25, points: { show: false } });
    series.push({ label: c.name + " max", stroke: "transparent", points: { show: false } });
    series.push({ label: c.name + " min", stroke: "transparent", points: { show: false } });
    const at = series.length - 3;
    bands.push({ series: [at + 1, at + 2], fill: color + "33" });
  });
  const width = chartWidth();
  const opts = {
    width,
    height: CHART_HEIGHT,
    series,
    bands,
    legend: { show: false },
    cursor: { drag: { x: true, y: false } },
    scales: {
      x: { time: false },
      y: {
        range: (u, min, max) => {
          for (const [c] of channels) {
            if (c.band) {
              min = Math.min(min, c.band[0]);
              max = Math.max(max, c.band[1]);
            }
          }
          if (!Number.isFinite(min) || !Number.isFinite(max)) return [-1, 1];
          const pad = (max - min) * 0.05 || Math.abs(max) * 0.1 || 1;
          return [min - pad, max + pad];
        },
      },
    },
    axes: [{ label: "physics time, s" }, { size: 64, splits: ySplits, values: yValues }],
    hooks: {
      drawClear: [(u) => shadeAlarms(u)],
      draw: [(u) => drawBands(u, channels), (u) => { div.dataset.yticks = (u.yLabels || []).join("|"); }],
      setSelect: [(u) => { if (u.select.width > 0) pause(true); }],
    },
  };
  const chart = new uPlot(opts, emptyData(channels.length), div);
  chart.over.addEventListener("dblclick", () => goLive());
  return { panel, chart, channels: channels.map(([, i]) => i) };
}

// At least three labelled ticks on every plot, however short it is: the largest step of 1, 2,
// 2.5 or 5 times a power of ten that the range holds three times.
function tickStep(span) {
  const raw = span / 3;
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  for (const m of [5, 2.5, 2, 1]) if (m * p <= raw * (1 + 1e-9)) return m * p;
  return p;
}

function ySplits(u, axis, min, max) {
  if (!(Number.isFinite(min) && Number.isFinite(max) && max > min)) return [];
  const step = tickStep(max - min);
  const out = [];
  for (let k = Math.ceil(min / step - 1e-9); k * step <= max + step * 1e-9; k++) out.push(k * step);
  return out;
}

// Each tick with the decimals its step needs, never "-0".
function yValues(u, splits) {
  const step = splits.length > 1 ? splits[1] - splits[0] : 1;
  let labels;
  if (step < 1e-3 || step >= 1e5) {
    labels = splits.map((v) => (Math.abs(v) < step / 2 ? "0" : v.toExponential(1)));
  } else {
    let d = 0;
    while (d < 6 && Math.abs(step * 10 ** d - Math.round(step * 10 ** d)) > 1e-6) d++;
    labels = splits.map((v) => (Math.abs(v) < step / 2 ? 0 : v).toFixed(d));
  }
  u.yLabels = labels;
  return labels;
}

function chartWidth() {
  return Math.max(300, $("panels").clientWidth - 12);
}

function emptyData(n) {
  return [[], ...Array.from({ length: 3 * n }, () => [])];
}

function shadeAlarms(u) {
  const ctx = u.ctx;
  const { top, height } = u.bbox;
  const [x0, x1] = [u.scales.x.min, u.scales.x.max];
  if (x0 === undefined || x0 === null) return;
  ctx.save();
  ctx.fillStyle = ALARM_FILL;
  for (const a of state.alarms) {
    const end = a.cleared_s ?? state.latestT ?? a.raised_s;
    if (end < x0 || a.raised_s > x1) continue;
    const l = u.valToPos(Math.max(a.raised_s, x0), "x", true);
    const r = u.valToPos(Math.min(end, x1), "x", true);
    ctx.fillRect(l, top, Math.max(r - l, 2), height);
  }
  ctx.restore();
}

function drawBands(u, channels) {
  const ctx = u.ctx;
  const { left, width } = u.bbox;
  ctx.save();
  ctx.setLineDash([6, 4]);
  ctx.lineWidth = 1;
  channels.forEach(([c], k) => {
    if (!c.band) return;
    ctx.strokeStyle = COLORS[k % COLORS.length];
    for (const v of c.band) {
      const y = u.valToPos(v, "y", true);
      ctx.beginPath();
      ctx.moveTo(left, y);
      ctx.lineTo(left + width, y);
      ctx.stroke();
    }
  });
  ctx.restore();
}

function onTick(m) {
  if (m.seq <= state.seq) return; // the history and the live stream may overlap
  state.seq = m.seq;
  if (m.restart) reset();
  if (m.samples > 0 && m.t1 !== null) {
    state.t.push(m.t1);
    m.last.forEach((v, i) => {
      state.last[i].push(v);
      state.lo[i].push(m.lo[i]);
      state.hi[i].push(m.hi[i]);
      const recent = state.recent[i];
      recent.push([m.t1, m.lo[i], m.hi[i], v]);
      while (recent.length && recent[0][0] < m.t1 - 1) recent.shift();
    });
    state.latestT = m.t1;
    let drop = 0;
    while (drop < state.t.length && state.t[drop] < m.t1 - KEEP_S) drop++;
    if (drop > 0) {
      state.t.splice(0, drop);
      for (const a of [state.lo, state.hi, state.last]) a.forEach((s) => s.splice(0, drop));
    }
    state.dirty = true;
  }
  for (const e of m.seq > state.helloSeq ? m.events : []) {
    if (e.raised) {
      state.alarms.push({ class: e.class, raised_s: e.t, cleared_s: null, frame: e.frame, why: e.why });
    } else {
      const open = [...state.alarms].reverse().find((a) => a.class === e.class && a.cleared_s === null);
      if (open) open.cleared_s = e.t;
    }
  }
  if (m.events.length) renderAlarmLog();
  renderHeader(m);
}

function renderHeader(m) {
  const live = {
    live: ["live", "live"],
    waiting: ["waiting", "waiting for the observer service"],
    "no-frames": ["no-frames", `no frames for ${Math.floor(m.silent_s)} s`],
    "service-gone": ["service-gone", "service gone"],
  }[m.liveness];
  setBadge(live[0], live[1]);
  $("status").textContent = "status " + (m.status ?? "-") + (m.frame !== null ? ` (frame ${m.frame})` : "");
  const alarms = $("alarms");
  alarms.textContent = "alarms " + (m.standing.length ? m.standing.join("+") : "-");
  alarms.className = "field" + (m.standing.length ? " raised" : "");
  const c = m.counts;
  $("counts").textContent = `frames ${c.frames}, lost ${c.lost}, rejected ${c.rejected}, reinitialised ${c.reinitialised}`;
  $("compute").textContent = `compute p50 ${fmt(m.compute_us[0])} us, p99 ${fmt(m.compute_us[1])} us`;
  const trip = $("round-trip");
  const reported = m.round_trip_us[0] !== null;
  trip.textContent = reported
    ? `sitl round trip p50 ${fmt(m.round_trip_us[0])} us, p99 ${fmt(m.round_trip_us[1])} us`
    : "sitl round trip not reported";
  trip.className = "field" + (reported ? "" : " quiet");
  const rows = $("channels").querySelectorAll("tbody tr");
  rows.forEach((tr, i) => {
    const recent = state.recent[i] || [];
    const lows = recent.map((r) => r[1]).filter(Number.isFinite);
    const highs = recent.map((r) => r[2]).filter(Number.isFinite);
    tr.querySelector(".last").textContent = fmt(m.last[i] ?? (recent.length ? recent[recent.length - 1][3] : null));
    tr.querySelector(".min").textContent = lows.length ? fmt(Math.min(...lows)) : "-";
    tr.querySelector(".max").textContent = highs.length ? fmt(Math.max(...highs)) : "-";
    const band = state.hello.channels[i].band;
    const out = band && ((highs.length && Math.max(...highs) > band[1]) || (lows.length && Math.min(...lows) < band[0]));
    tr.className = out ? "alarm" : "";
  });
}

// The alarms that stand, at the top of the page, for every viewer, however late they joined.
function renderStanding() {
  const open = state.alarms.filter((a) => a.cleared_s === null);
  const banner = $("standing");
  banner.hidden = open.length === 0;
  banner.textContent = open.length === 0 ? "" : "ALARM " +
    open.map((a) => `${a.class} since ${a.raised_s.toFixed(2)} s`).join(", ");
}

function renderAlarmLog() {
  renderStanding();
  const body = $("alarm-log").querySelector("tbody");
  body.innerHTML = "";
  for (const a of [...state.alarms].reverse().slice(0, 50)) {
    const tr = document.createElement("tr");
    tr.className = a.cleared_s === null ? "alarm" : "";
    tr.innerHTML = `<td>${a.class}</td><td>${a.raised_s.toFixed(3)}</td><td>${a.cleared_s === null ? "standing" : a.cleared_s.toFixed(3)}</td><td class="why"></td>`;
    tr.querySelector(".why").textContent = a.why ?? "";
    body.appendChild(tr);
  }
  state.dirty = true;
}

function redraw(now) {
  if (state.dirty && !state.paused && state.hello && now - state.drawn >= DRAW_MS) {
    state.dirty = false;
    state.drawn = now;
    const t1 = state.latestT ?? 0;
    for (const { chart, channels } of state.charts) {
      const data = [state.t];
      for (const i of channels) data.push(state.last[i], state.hi[i], state.lo[i]);
      chart.setData(data, false);
      chart.setScale("x", { min: t1 - state.windowS, max: t1 });
    }
  }
  requestAnimationFrame(redraw);
}

function pause(on) {
  state.paused = on;
  $("pause").textContent = on ? "Resume" : "Pause";
  if (!on) state.dirty = true;
}

function goLive() {
  for (const { chart } of state.charts) chart.setSelect({ left: 0, width: 0, top: 0, height: 0 }, false);
  pause(false);
}

function connect() {
  // ?instance=N: that vehicle's plots, when the dashboard shows several
  const socket = new WebSocket(`ws://${location.host}/live${location.search}`);
  socket.onmessage = (event) => {
    const m = JSON.parse(event.data);
    if (m.type === "hello") build(m);
    else if (m.type === "tick") onTick(m);
  };
  socket.onclose = () => {
    setBadge("disconnected", "dashboard disconnected, reconnecting");
    setTimeout(connect, 1000);
  };
}

$("pause").addEventListener("click", () => pause(!state.paused));
$("live").addEventListener("click", goLive);
$("window").addEventListener("change", (e) => {
  state.windowS = Number(e.target.value);
  state.dirty = true;
});
window.addEventListener("resize", () => {
  for (const { chart } of state.charts) chart.setSize({ width: chartWidth(), height: CHART_HEIGHT });
});
// The overview of a swarm: every instance the dashboard shows, its liveness and standing
// alarms, each a link to its own plots; hidden when there is one.
async function pollVehicles() {
  try {
    state.vehicles = await (await fetch("/vehicles.json", { cache: "no-store" })).json();
    showVehicles();
  } catch (e) {
    // the dashboard is away: the badge says so; the overview waits for it
  }
  setTimeout(pollVehicles, 1000);
}

// The overview as last fetched, this page's vehicle marked (once its hello has come).
function showVehicles() {
  const vehicles = state.vehicles;
  const nav = $("vehicles");
  nav.hidden = vehicles.length < 2;
  const current = state.hello ? state.hello.instance : null;
  nav.replaceChildren(...vehicles.map((v) => {
    const a = document.createElement("a");
    a.href = `?instance=${v.instance}`;
    a.dataset.instance = v.instance;
    const alarms = v.standing.length ? "alarms " + v.standing.join("+") : "no alarm";
    a.textContent = `instance ${v.instance}: ${v.liveness}, ${alarms}, ${v.frames} frames`;
    a.className = "vehicle" + (v.standing.length ? " raised" : "") + (v.liveness === "live" ? "" : " quiet");
    if (v.instance === current) a.setAttribute("aria-current", "page");
    return a;
  }));
}

window.dashboard = state; // for whoever wants to look from the console
connect();
pollVehicles();
requestAnimationFrame(redraw);
