// The annotation editor: an SVG scene (image, one <path> per label, overlays, vertex handles of the selected
// label only) that updates only what changed, so a view with thousands of polygons stays responsive.
import {
  nearestEdge, pathData, pointInPolygon, rotatedRect, meetsBrandnameCriterion, readingGuessed, wrapReading,
} from "./geometry.js";
import { LabelStore } from "./store.js";

const config = JSON.parse(document.getElementById("editor-config").textContent);
const view = config.view;
const SVG = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);
const stage = $("stage"), svg = $("svg"), world = $("world");
const layers = { labels: $("labels"), overlay: $("overlay"), handles: $("handles") };
const productsById = new Map(config.products.map((p) => [p.id, p]));
const productsBySlug = new Map(config.products.map((p) => [p.slug, p]));
$("product-list").replaceChildren(...config.products.map((p) => Object.assign(document.createElement("option"),
  { value: p.slug, textContent: p.brand })));

const ui = {
  tool: "select", selected: null, scale: 1, tx: 0, ty: 0, space: false,
  drawing: null, // {points: [], addTo: key|null}
  drag: null, // {kind: "vertex"|"move"|"pan"|"rect", ...}
  paths: new Map(), rects: new Map(), arrows: new Map(), items: new Map(),
  defaults: { kind: "object", product_id: null, instance: 0 },
};
let store;

// ---------- view transform ----------
function applyTransform() {
  world.setAttribute("transform", `translate(${ui.tx} ${ui.ty}) scale(${ui.scale})`);
  document.documentElement.style.setProperty("--handle-r", `${5 / ui.scale}px`);
  renderHandles();
}
function fit() {
  const box = stage.getBoundingClientRect();
  ui.scale = Math.min(box.width / view.width, box.height / view.height) * 0.98;
  ui.tx = (box.width - view.width * ui.scale) / 2;
  ui.ty = (box.height - view.height * ui.scale) / 2;
  applyTransform();
}
function toImage(event) {
  const box = svg.getBoundingClientRect();
  return [(event.clientX - box.left - ui.tx) / ui.scale, (event.clientY - box.top - ui.ty) / ui.scale];
}
const clampPt = ([x, y]) => [Math.min(view.width, Math.max(0, x)), Math.min(view.height, Math.max(0, y))];

// ---------- rendering (keyed: only changed labels are touched) ----------
function classes(label, key) {
  const draft = label.source === "prelabel" || label.source === "synthetic";
  return ["label", `kind-${label.kind}`, `status-${label.status}`, draft && label.status === "draft" ? "draft" : "",
    key === ui.selected ? "selected" : "", label.hidden ? "hidden" : ""].join(" ");
}
function renderLabel(key) {
  const label = store.get(key);
  let path = ui.paths.get(key);
  if (!label) {
    path?.remove(); ui.paths.delete(key);
    ui.rects.get(key)?.remove(); ui.rects.delete(key);
    ui.arrows.get(key)?.remove(); ui.arrows.delete(key);
    ui.items.get(key)?.remove(); ui.items.delete(key);
    return;
  }
  if (!path) {
    path = document.createElementNS(SVG, "path");
    path.dataset.key = key;
    layers.labels.appendChild(path);
    ui.paths.set(key, path);
  }
  path.setAttribute("d", pathData(label.polygon));
  path.setAttribute("class", classes(label, key));
  renderRect(key, label);
  renderItem(key, label);
}
// A brand name's rotated rectangle, its reading direction (confirmed, or guessed from the long side as the
// server does) and whether it meets the rule.
function brandInfo(label) {
  const rect = rotatedRect(label.polygon, config.criterion.near_square_ratio);
  if (!rect) return null;
  const guessed = readingGuessed(label);
  const reading = guessed ? rect.angle : wrapReading(label.reading_deg);
  return { ...rect, reading, guessed, ok: meetsBrandnameCriterion(reading, label.visible_fraction, config.criterion) };
}
function renderRect(key, label) {
  let poly = ui.rects.get(key), arrow = ui.arrows.get(key);
  if (label.kind !== "brandname" || label.hidden) {
    poly?.remove(); ui.rects.delete(key);
    arrow?.remove(); ui.arrows.delete(key);
    return;
  }
  const info = brandInfo(label);
  if (!info) return;
  if (!poly) {
    poly = document.createElementNS(SVG, "polygon");
    layers.overlay.appendChild(poly);
    ui.rects.set(key, poly);
    arrow = document.createElementNS(SVG, "path");
    layers.overlay.appendChild(arrow);
    ui.arrows.set(key, arrow);
  }
  poly.setAttribute("points", info.corners.map((p) => p.join(",")).join(" "));
  poly.setAttribute("class", `rrect ${info.ok ? "ok" : "bad"}${info.nearSquare ? " square" : ""}`);
  arrow.setAttribute("d", arrowPath(info));
  arrow.setAttribute("class", `reading ${info.ok ? "ok" : "bad"}${info.guessed ? " guessed" : ""}`);
  arrow.dataset.readingDeg = info.reading.toFixed(1);
  label._angle = info.angle;
  label._reading = info.reading;
  label._guessed = info.guessed;
  label._ok = info.ok;
}
// An arrow from the rectangle's centre along the reading direction (screen y points down), with its head.
function arrowPath(info) {
  const cx = info.corners.reduce((s, p) => s + p[0], 0) / 4, cy = info.corners.reduce((s, p) => s + p[1], 0) / 4;
  const t = (info.reading * Math.PI) / 180, ux = Math.cos(t), uy = -Math.sin(t);
  const long = Math.max(Math.hypot(info.corners[1][0] - info.corners[0][0], info.corners[1][1] - info.corners[0][1]),
    Math.hypot(info.corners[2][0] - info.corners[1][0], info.corners[2][1] - info.corners[1][1]));
  const len = Math.max(long / 2, 8), head = Math.min(len * 0.35, 14);
  const tx = cx + ux * len, ty = cy + uy * len;
  const h1 = [tx - head * (ux - uy * 0.5), ty - head * (uy + ux * 0.5)];
  const h2 = [tx - head * (ux + uy * 0.5), ty - head * (uy - ux * 0.5)];
  return `M${cx},${cy}L${tx},${ty}M${h1[0]},${h1[1]}L${tx},${ty}L${h2[0]},${h2[1]}`;
}
function readingText(label) {
  if (label.kind !== "brandname" || label._reading === undefined) return "";
  const guess = label._guessed ? " (guessed: O confirms, T turns)" : "";
  return ` · reads ${label._reading.toFixed(1)}°${guess}${label._ok ? "" : " ✗ fails the rule (reading beyond ±45° or hidden)"}`;
}
function describe(label) {
  const product = productsById.get(label.product_id)?.slug || "—";
  return `${label.kind} · ${product} · #${label.instance ?? 0} · ${label.status}${readingText(label)}`;
}
// Turn the selected brand name's reading direction by `delta` degrees (0: confirm the guess as it is).
function turnReading(key, delta) {
  const label = store.get(key);
  if (!label || label.kind !== "brandname") return;
  const info = brandInfo(label);
  if (!info) return;
  update(key, { reading_deg: Math.round(wrapReading(info.reading + delta) * 1000) / 1000, reading_guessed: false });
}
function renderItem(key, label) {
  let li = ui.items.get(key);
  if (!li) {
    li = document.createElement("li");
    li.dataset.key = key;
    li.append(Object.assign(document.createElement("button"), { className: "eye", title: "hide / show", textContent: "◉" }),
      Object.assign(document.createElement("span"), { className: "text" }));
    $("label-list").appendChild(li);
    ui.items.set(key, li);
  }
  const guessed = label.kind === "brandname" && label._guessed ? "guessed" : "";
  li.className = `${key === ui.selected ? "selected" : ""} ${label.hidden ? "hidden" : ""} kind-${label.kind} ${guessed}`;
  li.querySelector(".text").textContent = describe(label);
}
function renderHandles() {
  layers.handles.replaceChildren();
  const label = ui.selected && store?.get(ui.selected);
  if (!label || label.hidden) return;
  const frag = document.createDocumentFragment();
  label.polygon.forEach((part, p) => part.forEach((pt, i) => {
    const c = document.createElementNS(SVG, "circle");
    c.setAttribute("cx", pt[0]); c.setAttribute("cy", pt[1]); c.setAttribute("r", 5 / ui.scale);
    c.setAttribute("class", "handle"); c.dataset.part = p; c.dataset.vertex = i;
    frag.appendChild(c);
  }));
  layers.handles.appendChild(frag);
}
function moveHandle(part, index, pt) {
  const c = layers.handles.querySelector(`circle[data-part="${part}"][data-vertex="${index}"]`);
  if (c) { c.setAttribute("cx", pt[0]); c.setAttribute("cy", pt[1]); }
}
function renderCounts() {
  $("label-count").textContent = `${store.labels.size}`;
  const drafts = [...store.labels.values()].some((l) => l.status === "draft" && l.source !== "manual");
  $("draft-actions").hidden = !(config.user.reviewer && drafts);
}
function onChange(keys) {
  for (const key of keys) renderLabel(key);
  if (ui.selected && !store.get(ui.selected)) ui.selected = null;
  renderHandles();
  renderCounts();
  syncInputs();
}

// ---------- selection and properties ----------
function select(key) {
  const old = ui.selected;
  ui.selected = key;
  for (const k of [old, key]) if (k && store.get(k)) renderLabel(k);
  renderHandles();
  syncInputs();
  if (key) ui.items.get(key)?.scrollIntoView({ block: "nearest" });
}
function syncInputs() {
  const label = ui.selected && store.get(ui.selected);
  const src = label || ui.defaults;
  $("kind").value = src.kind;
  $("product").value = productsById.get(src.product_id)?.slug || "";
  $("instance").value = src.instance ?? 0;
}
function update(key, fields) {
  const label = store.get(key);
  if (!label) return;
  store.apply(new Map([[key, { ...structuredClone(label), ...fields }]]));
}
function setProperty(fields) {
  Object.assign(ui.defaults, fields);
  if (ui.selected) update(ui.selected, fields);
  else syncInputs();
}
$("kind").addEventListener("change", (e) => setProperty({ kind: e.target.value }));
$("product").addEventListener("change", (e) => {
  const product = productsBySlug.get(e.target.value.trim());
  if (e.target.value.trim() && !product) { e.target.classList.add("invalid"); return; }
  e.target.classList.remove("invalid");
  setProperty({ product_id: product ? product.id : null });
});
$("instance").addEventListener("change", (e) => setProperty({ instance: Math.max(0, parseInt(e.target.value, 10) || 0) }));
$("label-list").addEventListener("click", (e) => {
  const li = e.target.closest("li[data-key]");
  if (!li) return;
  if (e.target.classList.contains("eye")) toggleHidden(li.dataset.key);
  else select(li.dataset.key);
});
function toggleHidden(key) {
  const label = store.get(key);
  if (!label) return;
  label.hidden = !label.hidden; // a view setting, not an edit: no undo step, not saved
  renderLabel(key);
  renderHandles();
}

// ---------- drawing ----------
function setTool(tool) {
  cancelDrawing();
  ui.tool = tool;
  document.querySelectorAll("button[data-tool]").forEach((b) => b.classList.toggle("active", b.dataset.tool === tool));
  stage.dataset.tool = tool;
}
document.querySelectorAll("button[data-tool]").forEach((b) => b.addEventListener("click", () => setTool(b.dataset.tool)));
function cancelDrawing() {
  ui.drawing = null;
  $("rubber").setAttribute("points", "");
}
function rubber(cursor) {
  const pts = ui.drawing ? [...ui.drawing.points, ...(cursor ? [cursor] : [])] : [];
  $("rubber").setAttribute("points", pts.map((p) => p.join(",")).join(" "));
}
function finishPolygon() {
  const drawing = ui.drawing;
  cancelDrawing();
  if (!drawing || drawing.points.length < 3) return;
  addPart(drawing.points, drawing.addTo);
}
function addPart(points, addTo) {
  if (addTo && store.get(addTo)) {
    const label = structuredClone(store.get(addTo));
    label.polygon.push(points);
    store.apply(new Map([[addTo, label]]));
    select(addTo);
    return;
  }
  const key = store.newKey();
  const label = { kind: ui.defaults.kind, product_id: ui.defaults.product_id, instance: ui.defaults.instance,
    polygon: [points], source: "manual", status: "draft" };
  store.apply(new Map([[key, label]]));
  select(key);
}

// One click proposes the object's outline (RGB-D components, GrabCut without depth): a draft to adjust.
async function clickSegment(pt) {
  stage.classList.add("busy");
  try {
    const response = await fetch(`/api/v1/views/${view.id}/click-segment`, {
      method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify({ x: pt[0], y: pt[1] }),
    });
    const data = await response.json();
    if (!response.ok) { setSaveState("error", data.detail); return; }
    const key = store.newKey();
    store.apply(new Map([[key, { kind: ui.defaults.kind, product_id: ui.defaults.product_id, instance: ui.defaults.instance,
      polygon: data.polygon, source: "prelabel", status: "draft" }]]));
    select(key);
    setTool("select");
  } finally {
    stage.classList.remove("busy");
  }
}

// ---------- pointer interaction ----------
let frame = null;
function onFrame(fn) {
  if (frame) cancelAnimationFrame(frame);
  frame = requestAnimationFrame(() => { frame = null; fn(); });
}
stage.addEventListener("wheel", (e) => {
  e.preventDefault();
  const box = svg.getBoundingClientRect();
  const factor = Math.exp(-e.deltaY * 0.0015);
  const mx = e.clientX - box.left, my = e.clientY - box.top;
  ui.tx = mx - (mx - ui.tx) * factor;
  ui.ty = my - (my - ui.ty) * factor;
  ui.scale *= factor;
  applyTransform();
}, { passive: false });

stage.addEventListener("pointerdown", (e) => {
  stage.focus({ preventScroll: true });
  if (e.button === 1 || (e.button === 0 && ui.space)) {
    ui.drag = { kind: "pan", x: e.clientX, y: e.clientY, tx: ui.tx, ty: ui.ty };
    stage.setPointerCapture(e.pointerId);
    e.preventDefault();
    return;
  }
  if (e.button !== 0) return;
  const pt = clampPt(toImage(e));
  if (ui.tool === "polygon") {
    if (!ui.drawing) ui.drawing = { points: [], addTo: e.shiftKey ? ui.selected : null };
    const first = ui.drawing.points[0];
    if (first && ui.drawing.points.length >= 3 && Math.hypot(first[0] - pt[0], first[1] - pt[1]) * ui.scale < 8) {
      finishPolygon();
    } else {
      ui.drawing.points.push(pt);
      rubber();
    }
    return;
  }
  if (ui.tool === "click") {
    clickSegment(pt);
    return;
  }
  if (ui.tool === "rect") {
    ui.drag = { kind: "rect", start: pt, addTo: e.shiftKey ? ui.selected : null };
    stage.setPointerCapture(e.pointerId);
    return;
  }
  const handle = e.target.closest("circle.handle");
  if (handle && ui.selected) {
    const part = +handle.dataset.part, index = +handle.dataset.vertex;
    const label = store.get(ui.selected);
    if (e.altKey) {
      if (label.polygon[part].length > 3) {
        const next = structuredClone(label);
        next.polygon[part].splice(index, 1);
        store.apply(new Map([[ui.selected, next]]));
      }
      return;
    }
    ui.drag = { kind: "vertex", key: ui.selected, part, index, before: structuredClone(label) };
    stage.setPointerCapture(e.pointerId);
    return;
  }
  const path = e.target.closest("path.label");
  if (path) {
    const key = path.dataset.key;
    if (key === ui.selected) {
      ui.drag = { kind: "move", key, start: pt, before: structuredClone(store.get(key)) };
      stage.setPointerCapture(e.pointerId);
    } else {
      select(key);
    }
    return;
  }
  select(null);
});

stage.addEventListener("pointermove", (e) => {
  const drag = ui.drag;
  if (!drag) {
    if (ui.drawing) { const pt = clampPt(toImage(e)); onFrame(() => rubber(pt)); }
    return;
  }
  if (drag.kind === "pan") {
    ui.tx = drag.tx + e.clientX - drag.x;
    ui.ty = drag.ty + e.clientY - drag.y;
    onFrame(applyTransform);
    return;
  }
  const pt = clampPt(toImage(e));
  if (drag.kind === "rect") {
    const [x0, y0] = drag.start;
    drag.points = [[x0, y0], [pt[0], y0], pt, [x0, pt[1]]];
    onFrame(() => $("rubber").setAttribute("points", [...drag.points, drag.points[0]].map((p) => p.join(",")).join(" ")));
    return;
  }
  const label = store.get(drag.key);
  if (drag.kind === "vertex") {
    label.polygon[drag.part][drag.index] = pt;
    drag.moved = true;
    onFrame(() => {
      ui.paths.get(drag.key).setAttribute("d", pathData(label.polygon));
      moveHandle(drag.part, drag.index, pt);
      if (label.kind === "brandname") { renderRect(drag.key, label); showAngle(e, label); }
    });
  } else if (drag.kind === "move") {
    let dx = pt[0] - drag.start[0], dy = pt[1] - drag.start[1];
    const flat = drag.before.polygon.flat();
    dx = Math.min(view.width - Math.max(...flat.map((p) => p[0])), Math.max(-Math.min(...flat.map((p) => p[0])), dx));
    dy = Math.min(view.height - Math.max(...flat.map((p) => p[1])), Math.max(-Math.min(...flat.map((p) => p[1])), dy));
    label.polygon = drag.before.polygon.map((part) => part.map(([x, y]) => [x + dx, y + dy]));
    drag.moved = true;
    onFrame(() => {
      ui.paths.get(drag.key).setAttribute("d", pathData(label.polygon));
      if (label.kind === "brandname") renderRect(drag.key, label);
      renderHandles();
    });
  }
});

function endDrag(e) {
  const drag = ui.drag;
  ui.drag = null;
  if (!drag) return;
  if (frame) { cancelAnimationFrame(frame); frame = null; }
  $("angle-tip").hidden = true;
  if (drag.kind === "rect") {
    $("rubber").setAttribute("points", "");
    const pts = drag.points;
    if (pts && Math.abs(pts[2][0] - pts[0][0]) > 2 && Math.abs(pts[2][1] - pts[0][1]) > 2) addPart(pts, drag.addTo);
    return;
  }
  if ((drag.kind === "vertex" || drag.kind === "move") && drag.moved) store.commitEdit(drag.key, drag.before);
}
stage.addEventListener("pointerup", endDrag);
stage.addEventListener("pointercancel", endDrag);

stage.addEventListener("dblclick", (e) => {
  if (ui.tool === "polygon") {
    // the double-click's two clicks added the same point twice
    if (ui.drawing) ui.drawing.points.pop();
    finishPolygon();
    return;
  }
  const label = ui.selected && store.get(ui.selected);
  if (!label || ui.tool !== "select") return;
  const pt = toImage(e);
  let best = null;
  label.polygon.forEach((part, p) => {
    const edge = nearestEdge(pt, part);
    if (!best || edge.dist < best.dist) best = { ...edge, part: p };
  });
  if (best && best.dist * ui.scale < 10) {
    const next = structuredClone(label);
    next.polygon[best.part].splice(best.index + 1, 0, clampPt(best.point));
    store.apply(new Map([[ui.selected, next]]));
  }
});

function showAngle(e, label) {
  const tip = $("angle-tip");
  tip.hidden = false;
  tip.textContent = `reads ${label._reading.toFixed(1)}°${label._ok ? "" : " — fails the rule"}`;
  tip.className = `angle-tip ${label._ok ? "ok" : "bad"}`;
  const box = stage.getBoundingClientRect();
  tip.style.left = `${e.clientX - box.left + 14}px`;
  tip.style.top = `${e.clientY - box.top + 14}px`;
}

// ---------- review and drafts ----------
function setDraftStatus(keys, status) {
  const changes = new Map();
  for (const key of keys) {
    const label = store.get(key);
    if (label && label.status !== status) changes.set(key, { ...structuredClone(label), status });
  }
  if (changes.size) store.apply(changes);
}
const draftKeys = () => [...store.labels].filter(([, l]) => l.status === "draft" && l.source !== "manual").map(([k]) => k);
$("accept-all").addEventListener("click", () => setDraftStatus(draftKeys(), "accepted"));
$("reject-all").addEventListener("click", () => setDraftStatus(draftKeys(), "rejected"));

function renderReview(v) {
  $("review-status").textContent = v.review_status;
  $("review-status").className = `review ${v.review_status}`;
  $("review-comment").textContent = v.review_comment ? `${v.reviewed_by || "reviewer"}: ${v.review_comment}` : "";
  $("review-actions").hidden = !config.user.reviewer;
  const banner = $("banner");
  if (v.review_status === "rejected" && !store?.conflict) {
    banner.hidden = false;
    banner.className = "banner rejected";
    banner.textContent = `Rejected by ${v.reviewed_by || "a reviewer"}: ${v.review_comment || "(no comment)"}`;
  } else if (!store?.conflict) {
    banner.hidden = true;
  }
}
// Reviewing the view: only once every edit is saved, against the label set the reviewer sees; never reloads
// over edits (unsaved, in conflict or mid-merge ones stay where they are).
async function review(status) {
  await store.save();
  if (unsaved()) {
    showBanner("error", () => [el("span", "Save or resolve your edits before reviewing the view.")]);
    return;
  }
  const response = await fetch(`/api/v1/views/${view.id}/review`, {
    method: "POST", headers: { "content-type": "application/json" },
    body: JSON.stringify({ status, comment: $("review-text").value, labels_revision: store.revision }),
  });
  const text = await response.text();
  let data;
  try { data = JSON.parse(text); } catch { data = { detail: `${response.status} ${response.statusText}` }; }
  if (response.status === 409) {
    showBanner("conflict", () => [el("span", "The labels changed since you looked; the view was not reviewed. "),
      Object.assign(el("button", "Load the current labels", { id: "review-reload" }), { onclick: () => reload() })]);
    return;
  }
  if (!response.ok) {
    showBanner("error", () => [el("span", `Not reviewed: ${data.detail || response.status}`)]);
    return;
  }
  Object.assign(view, data);
  renderReview(view);
  if (!unsaved()) await reload();
}
$("review-accept").addEventListener("click", () => review("accepted"));
$("review-reject").addEventListener("click", () => review("rejected"));

// ---------- saving state and conflicts ----------
const SAVE_STATES = { saved: "saved", unsaved: "unsaved changes", saving: "saving…", conflict: "conflict",
  error: "not saved", retrying: "not saved — retrying", offline: "offline — retrying", merge: "merge: your choice" };
function showBanner(kind, build) {
  const banner = $("banner");
  banner.hidden = false;
  banner.className = `banner ${kind}`;
  banner.replaceChildren(...build());
}
const el = (tag, text, attrs = {}) => Object.assign(document.createElement(tag), { textContent: text }, attrs);
// A refused or failed save in words the person can act on: which label (as the list shows it), which field.
function problemText(problem) {
  const label = problem.key && store.get(problem.key);
  const where = label ? describe(label) : "the view's labels";
  return `${where}${problem.field ? ` — ${problem.field}` : ""}: ${problem.message}`;
}
function setSaveState(state, detail) {
  const badge = $("save-state");
  badge.textContent = SAVE_STATES[state] || state;
  badge.className = `save-state ${state}`;
  const banner = $("banner");
  if (state === "conflict") {
    showBanner("conflict", () => {
      const merge = el("button", "Merge: keep their changes and mine, field by field", { id: "conflict-merge" });
      const reload = el("button", "Load theirs, drop mine", { id: "conflict-reload", className: "bad" });
      merge.onclick = () => { banner.hidden = true; store.resolve("merge"); };
      reload.onclick = () => { banner.hidden = true; store.resolve("theirs"); };
      return [el("span", "Someone else changed this view's labels while you were editing. Your edits are kept here. "),
        merge, reload];
    });
  } else if (state === "merge") {
    showBanner("conflict", () => {
      const done = el("button", "Save the merge", { id: "merge-done" });
      done.onclick = () => {
        const picks = detail.map((_, i) => banner.querySelector(`input[name="ask-${i}"]:checked`)?.value || "mine");
        banner.hidden = true;
        store.choose((ask) => picks[detail.indexOf(ask)]);
      };
      return [el("span", "You and someone else both changed these fields; choose which to keep:"),
        el("ul", "", { className: "merge-asks" }), done];
    });
    banner.querySelector("ul.merge-asks").append(...detail.map((ask, i) => {
      const label = store.get(ask.key);
      const row = el("li", `${label ? describe(label) : `label ${ask.id}`} — ${ask.field}: `);
      for (const side of ["mine", "theirs"]) {
        const choice = el("label", ` ${side} (${JSON.stringify(ask[side])})`);
        choice.prepend(el("input", "", { type: "radio", name: `ask-${i}`, value: side, checked: side === "mine" }));
        row.append(choice);
      }
      return row;
    }));
  } else if (state === "error" || state === "retrying" || state === "offline") {
    const retry = detail?.retryInMs ? ` Trying again in ${Math.round(detail.retryInMs / 1000)} s.` : "";
    const fix = state === "error" ? " Fix it and the next edit saves again." : "";
    showBanner("error", () => {
      const problems = (detail?.problems || []).map((p) => el("li", problemText(p)));
      return [el("span", `Not saved: ${problems.length ? "" : detail?.message || ""}${retry}${fix}`),
        ...(problems.length ? [el("ul", "", { className: "save-problems" })] : [])];
    });
    banner.querySelector("ul.save-problems")?.append(...(detail?.problems || []).map((p) => el("li", problemText(p))));
  } else if (state === "saved" && banner.classList.contains("error")) {
    banner.hidden = true; // its cause is fixed
    renderReview(view);
  }
}
const unsaved = () => store && (store.dirty || store.saving || store.conflict || store.pendingMerge);
window.addEventListener("beforeunload", (e) => {
  if (unsaved()) { e.preventDefault(); e.returnValue = ""; }
});

// ---------- keyboard ----------
window.addEventListener("keydown", async (e) => {
  if (e.target instanceof HTMLInputElement || e.target instanceof HTMLTextAreaElement || e.target instanceof HTMLSelectElement) {
    if (e.key === "Escape") e.target.blur();
    return;
  }
  const ctrl = e.ctrlKey || e.metaKey;
  if (ctrl && e.key.toLowerCase() === "z") { e.preventDefault(); e.shiftKey ? store.redo() : store.undo(); return; }
  if (ctrl && e.key.toLowerCase() === "y") { e.preventDefault(); store.redo(); return; }
  if (ctrl) return;
  const label = ui.selected && store.get(ui.selected);
  switch (e.key) {
    case " ": ui.space = true; stage.classList.add("panning"); e.preventDefault(); break;
    case "v": case "V": setTool("select"); break;
    case "p": case "P": case "n": case "N": setTool("polygon"); break;
    case "r": case "R": setTool("rect"); break;
    case "c": case "C": setTool("click"); break;
    case "1": setProperty({ kind: "object" }); break;
    case "2": setProperty({ kind: "brandname" }); break;
    case "3": setProperty({ kind: "barcode" }); break;
    case "Enter": if (ui.drawing) finishPolygon(); break;
    case "Escape":
      if (!$("help").hidden) $("help").hidden = true;
      else if (ui.drawing) cancelDrawing();
      else select(null);
      break;
    case "Delete": case "Backspace":
      if (label) { store.apply(new Map([[ui.selected, null]])); e.preventDefault(); }
      break;
    case "a": case "A": if (label && config.user.reviewer) setDraftStatus([ui.selected], "accepted"); break;
    case "x": case "X": if (label && config.user.reviewer) setDraftStatus([ui.selected], "rejected"); break;
    case "h": case "H": if (label) toggleHidden(ui.selected); break;
    case "t": if (label) turnReading(ui.selected, 90); break;
    case "T": if (label) turnReading(ui.selected, 180); break;
    case "o": case "O": if (label) turnReading(ui.selected, 0); break;
    case "f": case "F": fit(); break;
    case "?": $("help").hidden = !$("help").hidden; break;
    case ",": case "PageUp": go(config.prev); break;
    case ".": case "PageDown": go(config.next); break;
    default: return;
  }
});
window.addEventListener("keyup", (e) => { if (e.key === " ") { ui.space = false; stage.classList.remove("panning"); } });
async function go(id) {
  if (!id) return;
  await store.save();
  if (store.conflict) return;
  window.location.href = `/views/${id}/edit`;
}
$("prev").addEventListener("click", () => go(config.prev));
$("next").addEventListener("click", () => go(config.next));
$("prev").disabled = !config.prev;
$("next").disabled = !config.next;
$("undo").addEventListener("click", () => store.undo());
$("redo").addEventListener("click", () => store.redo());
$("fit").addEventListener("click", fit);
$("help-button").addEventListener("click", () => { $("help").hidden = !$("help").hidden; });
$("depth-toggle").disabled = !view.has_depth;
$("depth-toggle").addEventListener("change", (e) => {
  const img = $("depth");
  if (!img.getAttribute("href")) img.setAttribute("href", `/api/v1/views/${view.id}/depth/preview`);
  img.setAttribute("visibility", e.target.checked ? "visible" : "hidden");
});

// ---------- start ----------
function load(set) {
  layers.labels.replaceChildren(); layers.overlay.replaceChildren(); $("label-list").replaceChildren();
  ui.paths.clear(); ui.rects.clear(); ui.arrows.clear(); ui.items.clear(); ui.selected = null;
  store = new LabelStore(view.id, set.labels_revision, set.data, onChange, setSaveState);
  for (const key of store.labels.keys()) renderLabel(key);
  renderHandles();
  renderCounts();
  setSaveState("saved");
  window.editor = { store, ui, ready: true };
}
async function reload() {
  const response = await fetch(`/api/v1/views/${view.id}/labels`);
  load(await response.json());
}
setTool("select");
fit();
window.addEventListener("resize", fit);
renderReview(view);
await reload();
document.body.dataset.ready = "1";
