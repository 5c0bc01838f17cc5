// The dataset page's pre-labeller panel: start training and pre-labelling jobs, follow their progress, cancel.
const panel = document.getElementById("prelabel");
const datasetId = Number(panel.dataset.dataset);
const list = document.getElementById("prelabel-jobs");
const KINDS = ["prelabel-train", "prelabel-run"];
const shown = new Map();

function row(job) {
  let li = shown.get(job.id);
  if (!li) {
    li = document.createElement("li");
    li.dataset.job = job.id;
    const make = (tag, props) => Object.assign(document.createElement(tag), props);
    li.append(make("span", { className: "what" }), " ", make("progress", { max: 1 }), " ",
      make("span", { className: "message" }), " ", make("button", { className: "bad cancel", textContent: "Cancel" }));
    li.querySelector(".cancel").addEventListener("click", () => fetch(`/api/v1/jobs/${job.id}/cancel`, { method: "POST" }));
    list.prepend(li);
    shown.set(job.id, li);
  }
  const what = job.kind === "prelabel-train" ? `training ${job.params.kind} model` : `pre-labelling with model ${job.params.model_id}`;
  li.querySelector(".what").textContent = `#${job.id} ${what}`;
  li.querySelector("progress").value = job.progress;
  const result = job.status === "succeeded" && job.result
    ? (job.result.model_id ? `model ${job.result.model_id}, held-out IoU ${job.result.heldout_iou?.toFixed(3) ?? "–"}`
      : `${job.result.labels} drafts on ${job.result.views} views`)
    : job.message;
  li.querySelector(".message").textContent = `${job.status}: ${result}`;
  li.className = `job ${job.status}`;
  li.querySelector(".cancel").hidden = !["queued", "running"].includes(job.status);
}

let reloadWhenIdle = false;
async function poll() {
  const jobs = [];
  for (const kind of KINDS) {
    const response = await fetch(`/api/v1/jobs?kind=${kind}&limit=10`);
    if (response.ok) jobs.push(...(await response.json()).data);
  }
  const mine = jobs.filter((j) => j.params.dataset_id === datasetId || j.params.dataset === panel.dataset.name);
  mine.sort((a, b) => a.id - b.id).forEach(row);
  const active = mine.some((j) => ["queued", "running"].includes(j.status));
  if (active) reloadWhenIdle = true;
  else if (reloadWhenIdle) { reloadWhenIdle = false; setTimeout(() => location.reload(), 1500); }
  setTimeout(poll, active ? 700 : 4000);
}

async function start(url, body) {
  const response = await fetch(url, { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body) });
  const data = await response.json();
  if (!response.ok) { alert(data.detail); return; }
  row(data);
  reloadWhenIdle = true;
}
panel.querySelectorAll("button[data-train]").forEach((b) =>
  b.addEventListener("click", () => start("/api/v1/prelabel/train", { dataset_id: datasetId, kind: b.dataset.train })));
document.getElementById("prelabel-run").addEventListener("click", () =>
  start("/api/v1/prelabel/run", { dataset_id: datasetId, model_id: Number(document.getElementById("prelabel-model").value) }));
poll();
