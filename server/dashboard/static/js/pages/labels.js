// What people keep about a run, on its page: tags (added and removed one by one), a note,
// archive (hide it from the default run list) and delete (for good, once the run is closed;
// the run's id typed again is the confirmation, as the API's ?confirm= asks). Each change is
// one PATCH or DELETE of /runs/{id} (docs/api.md, "Tags, notes, archive and delete").

import { api, enc, qs } from "../api.js";
import { errorBox, h, replace } from "../dom.js";
import * as fmt from "../format.js";

const TAG = /^[A-Za-z0-9][A-Za-z0-9_:+-]{0,39}$/; // protocol.wire.TAG_PATTERN
const MAX_NOTE = 4000; // protocol.wire.MAX_NOTE_CHARS

export function tagChips(tags, onRemove = null) {
  return (tags || []).map((t) => h("span", { class: "tag", dataset: { tag: t } },
    h("a", { href: `#/runs${qs({ tag: t })}`, title: `runs tagged ${t}` }, t),
    onRemove ? h("button", { type: "button", class: "tag-remove", "aria-label": `remove tag ${t}`, onclick: () => onRemove(t) }, "×") : null));
}

// Fills `target` with the run's labels and their controls; `changed(run)` gets the run the
// server answered after each change, `deleted()` is called once the run is gone.
export function labels(target, run, { signal, changed, deleted }) {
  const path = `/runs/${enc(run.id)}`;
  const notice = h("div", { class: "notice" });
  const patch = async (body, what) => {
    try {
      const next = await api(path, { method: "PATCH", body, signal });
      replace(notice);
      changed(next);
    } catch (err) {
      if (err.name === "AbortError") throw err;
      replace(notice, errorBox(err, `Could not ${what}`));
    }
  };
  const input = h("input", { type: "text", class: "tag-input", placeholder: "add a tag", maxlength: 40, "aria-label": "new tag" });
  const add = () => {
    const tag = input.value.trim();
    if (!tag) return;
    if (!TAG.test(tag)) {
      replace(notice, errorBox(new Error(`“${tag}” is not a tag: 1-40 letters, digits and _ : + - (starting with a letter or digit)`), "Could not add the tag"));
      return;
    }
    patch({ tags: [...new Set([...(run.tags || []), tag])] }, "add the tag");
  };
  input.addEventListener("keydown", (ev) => { if (ev.key === "Enter") { ev.preventDefault(); add(); } });
  const note = h("textarea", { class: "note-input", rows: 3, maxlength: MAX_NOTE, "aria-label": "note", placeholder: "a note about this run" });
  note.value = run.note || "";
  const saveNote = h("button", { type: "button", class: "btn", dataset: { action: "save-note" },
    onclick: () => patch({ note: note.value }, "save the note") }, "Save note");
  const archive = h("button", { type: "button", class: "btn", dataset: { action: "archive" },
    title: run.archived ? "list this run by default again" : "hide this run from the default run list (nothing is removed)",
    onclick: () => patch({ archived: !run.archived }, run.archived ? "unarchive the run" : "archive the run") },
  run.archived ? "Unarchive" : "Archive");
  const live = fmt.LIVE_STATUSES.has(run.status);
  const remove = h("button", { type: "button", class: "btn btn-danger", dataset: { action: "delete" }, disabled: live,
    title: live ? "cancel the run first: its task manager or workers may still be using it" : "delete the run for good",
    onclick: async () => {
      const typed = window.prompt(`Delete run “${run.name || run.id}” for good, with its evaluations, artifacts and validations? Type its id (${run.id}) to confirm.`);
      if (typed === null) return;
      if (typed.trim() !== run.id) {
        replace(notice, errorBox(new Error("the id typed is not this run's; nothing was deleted"), "Not deleted"));
        return;
      }
      try {
        await api(`${path}${qs({ confirm: run.id })}`, { method: "DELETE", signal });
        deleted();
      } catch (err) {
        if (err.name === "AbortError") throw err;
        replace(notice, errorBox(err, "Could not delete the run"));
      }
    } }, "Delete run");
  replace(target,
    h("div", { class: "tags" }, tagChips(run.tags, (t) => patch({ tags: run.tags.filter((x) => x !== t) }, "remove the tag")),
      input, h("button", { type: "button", class: "btn", dataset: { action: "add-tag" }, onclick: add }, "Add")),
    note, h("div", { class: "label-actions" }, saveNote, archive, remove,
      run.archived ? h("span", { class: "badge archived" }, "archived") : null),
    notice);
}
