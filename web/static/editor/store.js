// The editor's label set: undo/redo history of changes, and a debounced autosave that sends only what changed
// (labels created, updated, deleted) against the view's label-set revision and each label's revision
// (PATCH /api/v1/views/{id}/labels). A failed save never drops an edit: the edits stay marked unsaved, transient
// failures (network, 5xx, 429) are retried with backoff, refusals (422, 403) are shown and wait for the next edit,
// and a conflict (409) waits for the person to merge or reload.
import { readingGuessed } from "./geometry.js";

const HISTORY_LIMIT = 500;
const SAVE_DELAY_MS = 600;
const RETRY_FIRST_MS = 1000;
const RETRY_MAX_MS = 30000;

let nextKey = 1;
const clone = (label) => (label ? JSON.parse(JSON.stringify(label)) : null);

// The reading direction the editor sends: a brand name's confirmed one, or null (the server guesses it again
// from the long side, and keeps it flagged as a guess).
export const sentReading = (l) => (l.kind === "brandname" && !readingGuessed(l) ? l.reading_deg : null);
// What an edit can change, field by field (the unit of saving and of merging).
export const FIELDS = ["kind", "product_id", "instance", "polygon", "status", "source", "visible_fraction", "score",
  "reading_deg"];
const value = (l, f) => {
  if (f === "reading_deg") return sentReading(l);
  if (f === "instance") return l.instance ?? 0;
  if (f === "source") return l.source || "manual";
  if (f === "status") return l.status || "draft";
  return l[f] ?? null;
};
const same = (a, b) => JSON.stringify(a) === JSON.stringify(b);
const snapshot = (l) => clone(Object.fromEntries(FIELDS.map((f) => [f, value(l, f)])));
const changedFields = (l, base) => FIELDS.filter((f) => !same(value(l, f), base[f]));
const TRANSIENT = new Set([408, 425, 429, 500, 502, 503, 504]);

async function readBody(response) {
  const text = await response.text();
  try {
    return JSON.parse(text);
  } catch {
    return { detail: `${response.status} ${response.statusText || "error"}` };
  }
}

export class LabelStore {
  // onSaveState(state, detail): "saved" | "unsaved" | "saving" | "conflict" | "error" | "retrying" | "offline"
  constructor(viewId, revision, labels, onChange, onSaveState) {
    this.viewId = viewId;
    this.revision = revision;
    this.labels = new Map();
    for (const label of labels) this.labels.set(`k${nextKey++}`, label);
    this.base = new Map(); // id -> {revision, fields}: the server's state as last loaded or saved
    for (const label of labels) this.remember(label);
    this.undoStack = [];
    this.redoStack = [];
    this.onChange = onChange; // (keys: Set<string>) => void
    this.onSaveState = onSaveState;
    this.dirty = false;
    this.saving = null;
    this.timer = null;
    this.retryMs = 0;
    this.conflict = null;
    this.pendingMerge = null; // same-field conflicts of a merge, waiting for the person's choice
    this.refused = false; // the server refused the last save (422, 403): no retry until the next edit
  }

  remember(server) {
    this.base.set(server.id, { revision: server.revision, fields: snapshot(server) });
  }

  newKey() {
    return `k${nextKey++}`;
  }

  get(key) {
    return this.labels.get(key);
  }

  keyOf(id) {
    for (const [key, label] of this.labels) if (label.id === id) return key;
    return null;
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
    this.refused = false; // an edit: the refused state may be fixed, so it is worth a new save
    if (this.conflict || this.pendingMerge) return;
    this.onSaveState("unsaved");
    clearTimeout(this.timer);
    this.retryMs = 0; // a new edit is a new try: no backoff carried over
    this.timer = setTimeout(() => this.save(), SAVE_DELAY_MS);
  }

  // What changed since the server's last known state: created (no id), updated (only the changed fields, with
  // the label's revision), deleted (known ids no longer here).
  changes() {
    const create = [], createKeys = [], update = [], updateKeys = [], del = [];
    const present = new Set();
    for (const [key, l] of this.labels) {
      if (!l.id) {
        create.push(snapshot(l));
        createKeys.push(key);
        continue;
      }
      present.add(l.id);
      const base = this.base.get(l.id);
      if (!base) continue;
      const fields = changedFields(l, base.fields);
      if (!fields.length) continue;
      const item = { id: l.id, revision: base.revision };
      for (const f of fields) item[f] = value(l, f);
      update.push(item);
      updateKeys.push(key);
    }
    for (const [id, base] of this.base) if (!present.has(id)) del.push({ id, revision: base.revision });
    return { body: { labels_revision: this.revision, create, update, delete: del }, createKeys, updateKeys };
  }

  async save() {
    clearTimeout(this.timer);
    if (this.saving) return this.saving;
    if (!this.dirty || this.conflict || this.pendingMerge) return;
    const { body, createKeys, updateKeys } = this.changes();
    if (!body.create.length && !body.update.length && !body.delete.length) {
      this.dirty = false;
      this.onSaveState("saved");
      return;
    }
    this.dirty = false;
    this.onSaveState("saving");
    this.saving = (async () => {
      let response;
      try {
        response = await fetch(`/api/v1/views/${this.viewId}/labels`, {
          method: "PATCH",
          headers: { "content-type": "application/json" },
          body: JSON.stringify(body),
        });
      } catch (error) {
        this.failed("offline", { message: `cannot reach the server (${error})` }, true);
        return;
      }
      const data = await readBody(response);
      if (response.status === 409) {
        this.dirty = true;
        this.conflict = data.current || null;
        this.onSaveState("conflict", data);
        return;
      }
      if (!response.ok) {
        const problems = this.explain(data, createKeys, updateKeys);
        this.failed(TRANSIENT.has(response.status) ? "retrying" : "error", problems, TRANSIENT.has(response.status));
        return;
      }
      this.retryMs = 0;
      this.adopt(data, createKeys);
      this.onSaveState(this.dirty ? "unsaved" : "saved");
    })();
    try {
      await this.saving;
    } finally {
      this.saving = null;
    }
    // edits made while this save was on its way go out next; a refusal waits for the person's next edit
    if (this.dirty && !this.conflict && !this.pendingMerge && !this.timer && !this.refused) this.markDirty();
  }

  // A failed save: the edits stay unsaved; transient failures retry with backoff (1 s, 2 s, 4 s … 30 s).
  failed(state, detail, retry) {
    this.dirty = true;
    this.timer = null;
    this.refused = !retry;
    if (retry) {
      this.retryMs = Math.min(RETRY_MAX_MS, this.retryMs ? this.retryMs * 2 : RETRY_FIRST_MS);
      detail.retryInMs = this.retryMs;
      this.timer = setTimeout(() => { this.timer = null; this.save(); }, this.retryMs);
    }
    this.onSaveState(state, detail);
  }

  // The server's refusal in terms of the labels on screen: which label (by key), which field, what is wrong.
  explain(data, createKeys, updateKeys) {
    const errors = Array.isArray(data.errors) && data.errors.length ? data.errors : [{ field: "", message: data.detail }];
    return {
      message: data.detail || "the server refused the save",
      problems: errors.map((e) => {
        const m = /^(create|update|delete)\[(\d+)\]\.?(.*)$/.exec(e.field || "");
        const key = m ? (m[1] === "create" ? createKeys : m[1] === "update" ? updateKeys : [])[Number(m[2])] : null;
        return { key: key || null, field: m ? m[3] : e.field || "", message: e.message || String(e.detail || e) };
      }),
    };
  }

  // After a save: server ids for created labels, new revisions and the server's state as the new base, derived
  // geometry for labels not edited meanwhile.
  adopt(delta, createKeys) {
    this.revision = delta.labels_revision;
    const touched = new Set();
    delta.created.forEach((server, i) => {
      const key = createKeys[i];
      const label = key && this.labels.get(key);
      if (label) { label.id = server.id; label.revision = server.revision; touched.add(key); }
      this.remember(server);
    });
    for (const server of delta.updated) {
      this.remember(server);
      const key = this.keyOf(server.id);
      if (key) { this.labels.get(key).revision = server.revision; touched.add(key); }
    }
    for (const id of delta.deleted) this.base.delete(id);
    for (const key of touched) {
      const label = this.labels.get(key);
      const server = [...delta.created, ...delta.updated].find((s) => s.id === label.id);
      // not edited meanwhile: take what the server derived (geometry; a status sent back to review)
      if (server && changedFields(label, this.base.get(label.id).fields).every((f) => f === "status")) {
        label.angle_deg = server.angle_deg;
        label.meets_criterion = server.meets_criterion;
        label.status = server.status;
      }
    }
    this.onChange(touched);
  }

  // Conflict resolution. "theirs": load the server's set (local edits dropped on purpose). "merge": field by
  // field against the last common state: a field only I changed is mine, a field only they changed is theirs,
  // a field we both changed differently is asked (see choose()); labels they added stay, labels I added stay,
  // a label one side deleted while the other edited it stays with the edit.
  resolve(mode) {
    const current = this.conflict;
    this.conflict = null;
    if (!current) return;
    const keys = new Set(this.labels.keys());
    const oldBase = this.base;
    this.revision = current.labels_revision;
    this.base = new Map();
    for (const label of current.data) this.remember(label);
    if (mode === "merge") {
      const { labels, asks } = this.merged(current.data, oldBase);
      this.labels = labels;
      this.dirty = true;
      if (asks.length) this.pendingMerge = asks;
    } else {
      this.labels = new Map(current.data.map((l) => [this.newKey(), l]));
      this.undoStack = [];
      this.redoStack = [];
      this.dirty = false;
    }
    for (const k of this.labels.keys()) keys.add(k);
    this.onChange(keys);
    if (this.pendingMerge) this.onSaveState("merge", this.pendingMerge);
    else if (this.dirty) this.save();
    else this.onSaveState("saved");
  }

  // The person's answer for the fields both sides changed: choice(ask) -> "mine" | "theirs".
  choose(choice) {
    const asks = this.pendingMerge || [];
    this.pendingMerge = null;
    const keys = new Set();
    for (const ask of asks) {
      const label = this.labels.get(ask.key);
      if (!label) continue;
      const pick = choice(ask) === "theirs" ? ask.theirs : ask.mine;
      if (ask.field === "reading_deg") {
        label.reading_deg = pick;
        label.reading_guessed = pick == null;
      } else label[ask.field] = pick;
      keys.add(ask.key);
    }
    this.onChange(keys);
    this.dirty = true;
    this.save();
  }

  merged(theirs, oldBase) {
    const mine = new Map();
    const added = [];
    for (const [key, label] of this.labels) (label.id ? mine.set(label.id, [key, label]) : added.push([key, label]));
    const result = new Map();
    const asks = [];
    for (const their of theirs) {
      const base = oldBase.get(their.id);
      const local = mine.get(their.id);
      if (!base) { result.set(this.newKey(), their); continue; } // theirs, new
      if (!local) { // I deleted it: it goes, unless they changed it meanwhile
        if (changedFields(their, base.fields).length) result.set(this.newKey(), their);
        continue;
      }
      const [key, label] = local;
      const out = { ...clone(their), hidden: label.hidden };
      for (const f of changedFields(label, base.fields)) {
        const theirsChanged = !same(value(their, f), base.fields[f]);
        if (theirsChanged && !same(value(their, f), value(label, f))) {
          asks.push({ key, id: their.id, field: f, mine: value(label, f), theirs: value(their, f) });
          continue; // theirs until the person chooses
        }
        if (f === "reading_deg") { out.reading_deg = label.reading_deg; out.reading_guessed = label.reading_guessed; }
        else out[f] = label[f];
      }
      result.set(key, out);
    }
    const stillThere = new Set(theirs.map((l) => l.id));
    for (const [id, [key, label]] of mine) {
      const base = oldBase.get(id);
      if (!stillThere.has(id) && base && changedFields(label, base.fields).length) { // they deleted, I edited
        delete label.id;
        result.set(key, label);
      }
    }
    for (const [key, label] of added) result.set(key, label);
    return { labels: result, asks };
  }
}
