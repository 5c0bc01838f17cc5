// The placement-trials page: the plot of baseline against active place success per Table III row (bars with 95%
// Wilson interval whiskers), the list of the runs' trials with filters, and one trial's state timeline (states as
// coloured segments along time, transitions with their reasons), sensor traces and key-frame strip.
// Everything is drawn with DOM calls, SVG attributes and CSSOM properties: the CSP allows no inline script or style.
const data = JSON.parse(document.getElementById("trials-data").textContent);
const SVG_NS = "http://www.w3.org/2000/svg";
const METHOD_COLOURS = { baseline: "#98a2b3", active: "#2f6fed" };
// the states of robot/placement_fsm.py (others get a colour from their name)
const STATE_COLOURS = {
  perceive_object: "#9e77ed", plan_suction: "#36bffa", suction_pick: "#f79009", check_suction: "#fdb022",
  present: "#ee46bc", check_presented: "#f670c7", set_down: "#c11574", perceive: "#7f56d9", plan: "#0ba5ec", pick: "#dc6803",
  check_grasp: "#fec84b", place: "#12b76a", check_place: "#6ce9a6", placed: "#067647", failed: "#d92d20",
};
const PALETTE = ["#4e79a7", "#f28e2b", "#59a14f", "#b07aa1", "#76b7b2", "#edc948", "#ff9da7", "#9c755f"];

function svg(tag, attrs = {}, parent = null, text = null) {
  const el = document.createElementNS(SVG_NS, tag);
  for (const [key, value] of Object.entries(attrs)) el.setAttribute(key, value);
  if (text !== null) el.textContent = text;
  if (parent) parent.append(el);
  return el;
}

function html(tag, props = {}, parent = null) {
  const el = Object.assign(document.createElement(tag), props);
  if (parent) parent.append(el);
  return el;
}

function stateColour(name) {
  if (STATE_COLOURS[name]) return STATE_COLOURS[name];
  let hash = 0;
  for (const c of name) hash = (hash * 31 + c.charCodeAt(0)) >>> 0;
  return PALETTE[hash % PALETTE.length];
}

const fmt = (x) => x.toFixed(2);
const interval = (cell) => `${fmt(cell.rate)} [${fmt(cell.low)}, ${fmt(cell.high)}] (${cell.successes} of ${cell.trials})`;

// --- the choice of benchmark and perception applies at once ---------------------------------------------------------
for (const select of document.querySelectorAll("#trials-choice select")) {
  select.addEventListener("change", () => select.form.submit());
}

// --- the plot -------------------------------------------------------------------------------------------------------
function rowName(row, rows) {
  if (!row.brand_facing) return row.label;
  const group = rows.find((r) => r.group && r.subset === row.subset);
  return `${group ? group.label : row.subset} ${row.label}`;
}

function drawPlot() {
  const plot = document.getElementById("plot");
  const leaves = data.rows.filter((r) => !r.group);
  const width = Number(plot.getAttribute("width"));
  const height = Number(plot.getAttribute("height"));
  const left = 44, right = 12, top = 28, bottom = 56;
  const plotH = height - top - bottom;
  const groupW = (width - left - right) / leaves.length;
  const barW = Math.min(26, groupW / 3);
  const y = (rate) => top + plotH * (1 - rate);
  plot.setAttribute("viewBox", `0 0 ${width} ${height}`);
  for (const tick of [0, 0.25, 0.5, 0.75, 1]) {
    svg("line", { x1: left, x2: width - right, y1: y(tick), y2: y(tick), stroke: "#eaecf0" }, plot);
    svg("text", { x: left - 6, y: y(tick) + 4, "text-anchor": "end", "font-size": 11, fill: "#667085" }, plot, tick.toFixed(2));
  }
  svg("line", { x1: left, x2: left, y1: top, y2: top + plotH, stroke: "#d0d5dd" }, plot);
  let bars = 0;
  leaves.forEach((row, i) => {
    const centre = left + groupW * (i + 0.5);
    ["baseline", "active"].forEach((method, k) => {
      const cell = row.cells[method].place;
      const x = centre + (k === 0 ? -barW - 1 : 1);
      if (!cell) {
        svg("text", { x: x + barW / 2, y: y(0) - 4, "text-anchor": "middle", "font-size": 11, fill: "#98a2b3" }, plot, "-");
        return;
      }
      const bar = svg("rect", {
        class: "bar", x, y: y(cell.rate), width: barW, height: Math.max(0.5, y(0) - y(cell.rate)),
        fill: METHOD_COLOURS[method], "data-method": method, "data-row": row.subset + (row.brand_facing ? `/${row.brand_facing}` : ""),
      }, plot);
      svg("title", {}, bar, `${rowName(row, data.rows)}, ${method} place success ${interval(cell)}`);
      const mid = x + barW / 2;
      const whisker = { stroke: "#1d2330", "stroke-width": 1.2, class: "whisker" };
      svg("line", { ...whisker, x1: mid, x2: mid, y1: y(cell.low), y2: y(cell.high) }, plot);
      svg("line", { ...whisker, x1: mid - 4, x2: mid + 4, y1: y(cell.low), y2: y(cell.low) }, plot);
      svg("line", { ...whisker, x1: mid - 4, x2: mid + 4, y1: y(cell.high), y2: y(cell.high) }, plot);
      bars += 1;
    });
    const group = data.rows.find((r) => r.group && r.subset === row.subset);
    const first = row.brand_facing ? (group ? group.label : row.subset) : row.label;
    svg("text", { x: centre, y: top + plotH + 16, "text-anchor": "middle", "font-size": 11, fill: "#1d2330" }, plot, first);
    if (row.brand_facing) {
      svg("text", { x: centre, y: top + plotH + 30, "text-anchor": "middle", "font-size": 11, fill: "#667085" }, plot, row.label);
    }
  });
  const legend = svg("g", { class: "legend", transform: `translate(${left + 8}, 8)` }, plot);
  ["baseline", "active"].forEach((method, k) => {
    svg("rect", { x: k * 110, y: 0, width: 12, height: 12, fill: METHOD_COLOURS[method] }, legend);
    svg("text", { x: k * 110 + 17, y: 10, "font-size": 12, fill: "#1d2330" }, legend, method);
  });
  svg("text", { x: 230, y: 10, "font-size": 11, fill: "#667085" }, legend, "whiskers: 95% Wilson interval · - : not attempted or no trials");
  if (!bars) {
    svg("text", { x: width / 2, y: top + plotH / 2, "text-anchor": "middle", fill: "#667085" }, plot, "no trials yet");
  }
}

// --- the list of trials ---------------------------------------------------------------------------------------------
const tbody = document.querySelector("#trial-list tbody");
const filters = document.getElementById("trial-filters");
let trials = [];
let selected = null;

async function fetchRun(runId) {
  const rows = [];
  for (let offset = 0; ; offset += 1000) {
    const response = await fetch(`/api/v1/trials?run=${runId}&limit=1000&offset=${offset}`);
    if (!response.ok) break;
    const page = await response.json();
    rows.push(...page.data);
    if (rows.length >= page.count || !page.data.length) break;
  }
  return rows;
}

const mark = (v) => (v === true ? "✓" : v === false ? "✗" : "–");

function outcomeText(t) {
  return Object.entries(t.outcomes).map(([stage, v]) => `${stage.replace("_", " ")} ${mark(v)}`).join(" · ");
}

function renderList() {
  tbody.replaceChildren();
  const want = Object.fromEntries(new FormData(filters));
  let shown = 0;
  for (const t of trials) {
    const outcome = !t.attempted ? "skipped" : t.succeeded ? "placed" : "failed";
    if ((want.method && t.method !== want.method) || (want.subset && t.subset !== want.subset)
      || (want.outcome && outcome !== want.outcome) || (want.retry === "first" && t.retry)
      || (want.retry === "retry" && !t.retry)) continue;
    const tr = html("tr", { tabIndex: 0 }, tbody);
    tr.dataset.trial = t.id;
    tr.dataset.outcome = outcome;
    const cells = [t.id, t.method, t.scene, t.instance, t.product, t.subset, t.brand_facing, t.bin,
      t.retry ? "retry" : "first", t.attempted ? outcomeText(t) : "not attempted", t.final_place ?? "", t.failure ?? ""];
    for (const value of cells) html("td", { textContent: String(value) }, tr);
    if (t.id === selected) tr.style.background = "#e3ecff";
    tr.addEventListener("click", () => show(t.id));
    tr.addEventListener("keydown", (event) => { if (event.key === "Enter") show(t.id); });
    shown += 1;
  }
  document.getElementById("trial-count").textContent = `${shown} of ${trials.length} trial(s)`;
}

async function loadTrials() {
  const runs = Object.values(data.runs).filter(Boolean);
  const lists = await Promise.all(runs.map((run) => fetchRun(run.id)));
  trials = lists.flat().sort((a, b) => a.id - b.id);
  renderList();
  document.body.dataset.ready = "1";
}
for (const select of filters.querySelectorAll("select")) select.addEventListener("change", renderList);

// --- one trial: timeline, traces, transitions, key frames ----------------------------------------------------------
function segments(t) {
  const steps = t.transitions;
  if (!steps.length) return { parts: [], end: t.sim_seconds || 1 };
  const end = Math.max(t.sim_seconds, steps[steps.length - 1].t_s, 1e-3);
  const parts = [{ state: steps[0].source, from: 0, to: steps[0].t_s }];
  steps.forEach((step, i) => {
    parts.push({ state: step.target, from: step.t_s, to: i + 1 < steps.length ? steps[i + 1].t_s : end, reason: step.reason });
  });
  return { parts, end };
}

function drawTimeline(t) {
  const timeline = document.getElementById("timeline");
  timeline.replaceChildren();
  const width = Number(timeline.getAttribute("width"));
  const left = 10, right = 10, top = 8, barH = 30;
  const { parts, end } = segments(t);
  timeline.setAttribute("viewBox", `0 0 ${width} ${timeline.getAttribute("height")}`);
  if (!parts.length) {
    svg("text", { x: left, y: top + 20, fill: "#667085" }, timeline, "no state log");
    return end;
  }
  const x = (s) => left + ((width - left - right) * s) / end;
  for (const part of parts) {
    const w = Math.max(2, x(part.to) - x(part.from));
    const rect = svg("rect", {
      class: "segment", "data-state": part.state, x: x(part.from), y: top, width: w, height: barH,
      fill: stateColour(part.state), stroke: "#fff", "stroke-width": 1,
    }, timeline);
    const why = part.reason ? ` (entered: ${part.reason})` : "";
    svg("title", {}, rect, `${part.state}: ${fmt(part.from)}–${fmt(part.to)} s${why}`);
    if (w > part.state.length * 6.5 + 6) {
      svg("text", { x: x(part.from) + 4, y: top + 19, "font-size": 11, fill: "#fff", "pointer-events": "none" }, timeline, part.state);
    }
  }
  for (const step of t.transitions) {
    const tick = svg("line", { class: "transition", x1: x(step.t_s), x2: x(step.t_s), y1: top - 4, y2: top + barH + 4, stroke: "#1d2330" }, timeline);
    svg("title", {}, tick, `${fmt(step.t_s)} s: ${step.source} → ${step.target}: ${step.reason}`);
  }
  for (let k = 0; k <= 4; k += 1) {
    const s = (end * k) / 4;
    svg("text", { x: x(s), y: top + barH + 20, "text-anchor": k === 0 ? "start" : k === 4 ? "end" : "middle", "font-size": 11, fill: "#667085" }, timeline, `${fmt(s)} s`);
  }
  return end;
}

function drawTraces(t, end) {
  const traces = document.getElementById("traces");
  traces.replaceChildren();
  const names = Object.keys(t.traces).filter((n) => t.traces[n].length > 1);
  const rowH = 46, width = Number(traces.getAttribute("width")), left = 10, right = 10;
  traces.setAttribute("height", names.length * rowH);
  traces.setAttribute("viewBox", `0 0 ${width} ${names.length * rowH}`);
  const x = (s) => left + ((width - left - right) * s) / end;
  names.forEach((name, i) => {
    const rows = t.traces[name];
    const top = i * rowH + 14, h = rowH - 20;
    svg("text", { x: left, y: top - 3, "font-size": 11, fill: "#667085" }, traces, name);
    const columns = rows[0].length - 1;
    for (let c = 1; c <= columns; c += 1) {
      const values = rows.map((r) => r[c]);
      const lo = Math.min(...values), hi = Math.max(...values);
      const y = (v) => top + h - (hi > lo ? ((v - lo) / (hi - lo)) * h : h / 2);
      const points = rows.map((r) => `${x(r[0]).toFixed(1)},${y(r[c]).toFixed(1)}`).join(" ");
      const line = svg("polyline", { class: "trace", points, fill: "none", stroke: PALETTE[(c - 1) % PALETTE.length], "stroke-width": 1.4 }, traces);
      svg("title", {}, line, `${name}[${c}]: ${lo.toPrecision(3)} … ${hi.toPrecision(3)}`);
    }
  });
}

async function show(id) {
  const response = await fetch(`/api/v1/trials/${id}`);
  if (!response.ok) return;
  const t = await response.json();
  selected = id;
  for (const tr of tbody.querySelectorAll("tr")) tr.style.background = Number(tr.dataset.trial) === id ? "#e3ecff" : "";
  const detail = document.getElementById("trial-detail");
  detail.hidden = false;
  detail.dataset.trial = id;
  document.getElementById("trial-title").textContent =
    `Trial ${t.id}: ${t.method} on ${t.scene}, object ${t.instance} (${t.product})${t.retry ? ", retry" : ""}`;
  const ended = t.final_place ? `ended in ${t.final_place}` : "end not recorded";
  const failure = t.failure ? ` · failure: ${t.failure}` : "";
  document.getElementById("trial-summary").textContent =
    `${t.subset}, brand ${t.brand_facing}, for bin ${t.bin} · ${t.attempted ? outcomeText(t) : "not attempted"} · ${ended}${failure} · ${fmt(t.sim_seconds)} s simulated · seed ${t.seed} · ${t.perception} perception`;
  const end = drawTimeline(t);
  drawTraces(t, end);
  const list = document.getElementById("transitions");
  list.replaceChildren();
  for (const step of t.transitions) {
    html("li", { textContent: `${fmt(step.t_s)} s  ${step.source} → ${step.target}: ${step.reason}` }, list);
  }
  const strip = document.getElementById("keyframes");
  strip.replaceChildren();
  if (!t.keyframes.length) html("li", { className: "hint", textContent: "no key frames recorded" }, strip);
  for (const frame of t.keyframes) {
    const li = html("li", {}, strip);
    const figure = html("a", { className: "thumb", href: frame.url, target: "_blank" }, li);
    html("img", { src: frame.url, alt: `${frame.moment} key frame` }, figure);
    html("span", { className: "tag", textContent: frame.moment }, figure);
  }
  detail.scrollIntoView({ block: "nearest" });
}

drawPlot();
loadTrials();
