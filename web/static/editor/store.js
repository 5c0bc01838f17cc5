// The editor's label set: undo/redo history of changes, and debounced autosave through the bulk-replace API
// with the view's label-set revision. A 409 never drops local edits: the caller decides to reload or overwrite.

import { readingGuessed } from "./geometry.js";

const HISTORY_LIMIT = 500;
const SAVE_DELAY_MS = 600;

let nextKey = 1;
const clone = (label) => (label ? JSON.parse(JSON.stringify(label)) : null);
// The reading direction the editor sends: a brand name's confirmed one, or null (the server guesses it again
// from the long side, and keeps it flagged as a guess).
export const sentReading = (l) => (l.kind === "brandname" && !readingGuessed(l) ? l.reading_deg : null);
// What an edit can change: the fingerprint that tells whether a label differs from the last saved state.
const fields = (l) => JSON.stringify([l.kind, l.product_id ?? null, l.instance ?? 0, l.polygon, l.status, l.source,
  l.visible_fraction ?? null, l.score ?? null, sentReading(l)]);

export class LabelStore {
  constructor(viewId, revision, labels, onChange, onSaveState) {
    this.viewId = viewId;
    this.revision = revision;
    this.labels = new Map();
    for (const label of labels) this.labels.set(`k${nextKey++}`, label);
    this.base = new Map(labels.map((l) => [l.id, fields(l)])); // the server's set as last loaded or saved
    this.undoStack = [];
    this.redoStack = [];
    this.onChange = onChange; // (keys: Set<string>) => void
    this.onSaveState = onSaveState; // (state: string, detail?) => void
    this.dirty = false;
    this.saving = null;
    this.timer = null;
    this.conflict = null;
  }

  newKey() {
    return `k${nextKey++}`;
  }

  get(key) {
    return this.labels.get(key);
  }

  // changes: Map<key, label | null>; recorded as one undo step.
  apply(changes, record = true) {
    const before = new Map();
    for (const key of changes.keys()) before.set(key, clone(this.labels.get(key) || null));
    for (const [key, label] of changes) {
      if (label === null) this.labels.delete(key);
      else this.labels.set(key, label);
    }
    if (record) {
      this.undoStack.push({ before, after: new Map([...changes].map(([k, v]) => [k, clone(v)])) });
      if (this.undoStack.length > HISTORY_LIMIT) this.undoStack.shift();
      this.redoStack = [];
    }
    this.onChange(new Set(changes.keys()));
    this.markDirty();
  }

  // Record an edit already made in place (a drag): one undo step from `before` to the label's current state.
  commitEdit(key, before) {
    const after = clone(this.labels.get(key) || null);
    this.undoStack.push({ before: new Map([[key, before]]), after: new Map([[key, after]]) });
    if (this.undoStack.length > HISTORY_LIMIT) this.undoStack.shift();
    this.redoStack = [];
    this.onChange(new Set([key]));
    this.markDirty();
  }

  undo() {
    const step = this.undoStack.pop();
    if (!step) return false;
    this.redoStack.push(step);
    this.apply(new Map([...step.before].map(([k, v]) => [k, clone(v)])), false);
    return true;
  }

  redo() {
    const step = this.redoStack.pop();
    if (!step) return false;
    this.undoStack.push(step);
    this.apply(new Map([...step.after].map(([k, v]) => [k, clone(v)])), false);
    return true;
  }

  markDirty() {
    this.dirty = true;
    if (this.conflict) return;
    this.onSaveState("unsaved");
    clearTimeout(this.timer);
    this.timer = setTimeout(() => this.save(), SAVE_DELAY_MS);
  }

  payload() {
    const keys = [...this.labels.keys()];
    const labels = keys.map((key) => {
      const l = this.labels.get(key);
      const item = {
        kind: l.kind, product_id: l.product_id ?? null, instance: l.instance ?? 0, polygon: l.polygon,
        source: l.source || "manual", status: l.status || "draft",
        visible_fraction: l.visible_fraction ?? null, score: l.score ?? null, reading_deg: sentReading(l),
      };
      if (l.id) item.id = l.id;
      return item;
    });
    return { keys, body: { labels_revision: this.revision, labels } };
  }

  async save() {
    clearTimeout(this.timer);
    if (this.saving) return this.saving;
    if (!this.dirty || this.conflict) return;
    const { keys, body } = this.payload();
    const created = keys.filter((k) => !this.labels.get(k).id);
    this.dirty = false;
    this.onSaveState("saving");
    this.saving = (async () => {
      let response;
      try {
        response = await fetch(`/api/v1/views/${this.viewId}/labels`, {
          method: "PUT",
          headers: { "content-type": "application/json" },
          body: JSON.stringify(body),
        });
      } catch (error) {
        this.dirty = true;
        this.onSaveState("offline", String(error));
        this.timer = setTimeout(() => this.save(), 3000);
        return;
      }
      const data = await response.json();
      if (response.status === 409) {
        this.dirty = true;
        this.conflict = data.current;
        this.onSaveState("conflict", data);
        return;
      }
      if (!response.ok) {
        this.dirty = true;
        this.onSaveState("error", data.detail || response.statusText);
        return;
      }
      this.adopt(data, keys, created);
      this.onSaveState(this.dirty ? "unsaved" : "saved");
    })();
    try {
      await this.saving;
    } finally {
      this.saving = null;
    }
    if (this.dirty && !this.conflict) this.markDirty();
  }

  // After a save: server ids for the labels this save created (in request order, they got ascending ids),
  // server geometry for labels not edited meanwhile.
  adopt(set, keys, created) {
    this.revision = set.labels_revision;
    this.base = new Map(set.data.map((l) => [l.id, fields(l)]));
    const known = new Set(keys.map((k) => this.labels.get(k)?.id).filter(Boolean));
    const fresh = set.data.filter((l) => !known.has(l.id)).sort((a, b) => a.id - b.id);
    const byId = new Map(set.data.map((l) => [l.id, l]));
    created.forEach((key, i) => {
      const label = this.labels.get(key);
      if (label && fresh[i]) label.id = fresh[i].id;
    });
    const touched = new Set();
    for (const [key, label] of this.labels) {
      const server = byId.get(label.id);
      if (!server) continue;
      label.angle_deg = server.angle_deg;
      label.meets_criterion = server.meets_criterion;
      label.revision = server.revision;
      touched.add(key);
    }
    this.onChange(touched);
  }

  // Conflict resolution. "theirs": load the server's set (local edits dropped on purpose). "merge": the
  // server's set plus every local change since the last save: labels only they changed or added stay theirs,
  // labels I changed are mine, labels I deleted go, labels I added are added.
  resolve(mode) {
    const current = this.conflict;
    this.conflict = null;
    if (!current) return;
    const keys = new Set(this.labels.keys());
    this.revision = current.labels_revision;
    if (mode === "merge") {
      this.labels = this.merged(current.data);
      this.dirty = true;
    } else {
      this.labels = new Map(current.data.map((l) => [this.newKey(), l]));
      this.undoStack = [];
      this.redoStack = [];
      this.dirty = false;
    }
    this.base = new Map(current.data.map((l) => [l.id, fields(l)]));
    for (const k of this.labels.keys()) keys.add(k);
    this.onChange(keys);
    if (this.dirty) this.save();
    else this.onSaveState("saved");
  }

  merged(theirs) {
    const mine = new Map();
    const added = [];
    for (const [key, label] of this.labels) (label.id ? mine.set(label.id, [key, label]) : added.push([key, label]));
    const changed = (label) => fields(label) !== this.base.get(label.id);
    const result = new Map();
    for (const label of theirs) {
      const local = mine.get(label.id);
      if (local) result.set(local[0], changed(local[1]) ? local[1] : { ...label, hidden: local[1].hidden });
      else if (!this.base.has(label.id)) result.set(this.newKey(), label); // theirs, new
      // else: I deleted it
    }
    const stillThere = new Set(theirs.map((l) => l.id));
    for (const [id, [key, label]] of mine) {
      if (!stillThere.has(id) && changed(label)) { delete label.id; result.set(key, label); } // they deleted, I edited
    }
    for (const [key, label] of added) result.set(key, label);
    return result;
  }
}
