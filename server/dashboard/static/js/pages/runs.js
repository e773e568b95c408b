// Runs: every run, newest first, filterable by status and tag (archived runs on request),
// paged with the API's cursors.

import { api, enc, hasToken, qs } from "../api.js";
import { command, empty, errorBox, h, replace } from "../dom.js";
import * as fmt from "../format.js";
import { tagChips } from "./labels.js";

const STATUSES = ["running", "created", "finished", "cancelled", "failed"];
const PAGE_SIZE = 50;
const POLL_MS = 5000;

// Cursors of the pages before the current one, per status filter, for "Previous".
const back = new Map();

// A co-evolution's umbrella run (docs/coevolution.md) has no evaluations of its own: its
// bodies learn in body runs, which its document lists. The list says what it is and shows
// its progress from its body runs, as `modgait runs` does (modgait/cli/umbrella.py).
const COEVOLUTION_DOCUMENT = "coevolution.json"; // taskmanager.coevolution.driver.DOCUMENT
const umbrellas = new Map(); // run id -> what the list shows of that umbrella (see umbrellaOf)
const notUmbrellas = new Set(); // ids of runs without evaluations of their own found to be none

// Only a run without evaluations of its own can be an umbrella (may_be_umbrella in
// modgait/cli/umbrella.py): only those cost an artifact listing, once each.
function mayBeUmbrella(run) {
  return !run.best && !Object.values(run.counts || {}).some(Boolean) && !run.validates;
}

// The evaluations an umbrella's body runs have used (umbrella_evaluations in
// modgait/cli/umbrella.py): the told body runs' (counted in the document) and the spent ones
// so far of the generation being driven (what fmt.progress counts of a run).
export async function umbrellaEvaluations(doc, opts) {
  const driven = await Promise.all((doc.pending?.runs || []).map((id) => api(`/runs/${enc(id)}`, opts)
    .then((body) => fmt.progress(body).done)
    .catch((err) => {
      if (err.status !== 404) throw err; // a body run deleted by hand counts nothing
      return 0;
    })));
  return driven.reduce((a, b) => a + b, doc.evaluations || 0);
}

// {loop, bodyRuns, evaluations, best} of an umbrella run, null for any other run. A live
// umbrella's document is read again on every poll; an ended one's is kept.
async function umbrellaOf(run, opts) {
  const known = umbrellas.get(run.id);
  if (known && known.ended) return known;
  if (!known) {
    if (notUmbrellas.has(run.id) || !mayBeUmbrella(run)) return null;
    const list = await api(`/runs/${enc(run.id)}/artifacts`, opts);
    if (!(list.artifacts || []).some((a) => a.name === COEVOLUTION_DOCUMENT)) {
      // a just created umbrella stores its document a moment later: ask again while created
      if (run.status !== "created") notUmbrellas.add(run.id);
      return null;
    }
  }
  const doc = await api(`/runs/${enc(run.id)}/artifacts/${COEVOLUTION_DOCUMENT}`, opts);
  const told = doc.told || [];
  const scored = told.filter((t) => Number.isFinite(t.fitness));
  const umbrella = {
    loop: doc.config?.loop || "?",
    bodyRuns: told.length + (doc.pending?.runs || []).length,
    evaluations: await umbrellaEvaluations(doc, opts),
    best: scored.length ? Math.max(...scored.map((t) => t.fitness)) : null,
    ended: !fmt.LIVE_STATUSES.has(run.status),
  };
  umbrellas.set(run.id, umbrella);
  return umbrella;
}

// what the list shows of each run that is an umbrella, by run id; a lookup that fails
// leaves that run an ordinary row rather than the whole list unshown
async function umbrellasOf(runs, signal) {
  const found = await Promise.all(runs.map((run) => umbrellaOf(run, { signal }).catch((err) => {
    if (err.name === "AbortError") throw err;
    return null;
  })));
  return new Map(runs.map((run, i) => [run.id, found[i]]).filter(([, u]) => u));
}

export function statusBadge(status) {
  return h("span", { class: ["badge", `status-${status}`] }, status);
}

export function progressBar(run, p = fmt.progress(run)) {
  const frac = p.total ? Math.min(1, p.done / p.total) : null;
  const bar = frac === null ? null
    : h("progress", { max: 1000, value: Math.round(frac * 1000), "aria-label": `progress ${p.label}` });
  return h("span", { class: "progress" }, bar, h("span", { class: "progress-label" }, p.label));
}

// `--server URL`, plus the token option when this server wants one (never the token itself)
export function serverArgs() {
  return `--server ${location.origin}${hasToken() ? " --token $MODGAIT_TOKEN" : ""}`;
}

export function workerCommand() {
  return `modgait worker ${serverArgs()}`;
}

function row(run, umbrella = null) {
  const href = `#/runs/${encodeURIComponent(run.id)}`;
  const bestFitness = umbrella ? umbrella.best : run.best ? run.best.fitness : null;
  const cells = [
    ["Run", [h("a", { href, class: "run-name" }, run.name || run.id),
      run.archived ? [" ", h("span", { class: "badge archived" }, "archived")] : null,
      run.tags && run.tags.length ? h("span", { class: "run-tags" }, tagChips(run.tags)) : null]],
    ["Status", statusBadge(run.status)],
    ["Robot", fmt.robot(run.problem)],
    ["Controller", fmt.controller(run.problem)],
    ["Algorithm", umbrella
      ? h("span", { class: "umbrella-kind", title: "the umbrella run of a co-evolution: its bodies learn in body runs" },
        `co-evolution · ${umbrella.loop}`, h("span", { class: "muted" }, ` · ${fmt.int(umbrella.bodyRuns)} body runs`))
      : fmt.algorithm(run)],
    ["Progress", umbrella ? progressBar(run, fmt.progress(run, umbrella.evaluations)) : progressBar(run)],
    ["Best fitness", h("span", { class: "num", dataset: { fitness: bestFitness ?? "" },
      title: umbrella ? "its best body run's" : null },
    fmt.fitness(bestFitness),
    !umbrella && !run.best && (run.counts?.failed || 0) > 0
      ? h("span", { class: "badge status-failed", title: "no evaluation succeeded: the run page says why" }, "all failed") : null)],
    ["Age", h("span", { title: fmt.localTime(run.created_at) }, fmt.ago(run.created_at))],
  ];
  const tr = h("tr", { class: ["clickable", umbrella ? "umbrella-run" : null], dataset: { runId: run.id } },
    cells.map(([label, v]) => h("td", { "data-label": label, class: label === "Best fitness" ? "num" : null }, v)));
  tr.addEventListener("click", (ev) => {
    if (ev.target.closest("a")) return;
    location.hash = href;
  });
  return tr;
}

// filter: {status, tag, archived} of the list shown
function filters({ status, tag, archived }) {
  const link = (value, label) => h("a", {
    href: `#/runs${qs({ status: value, tag, archived: archived ? "true" : "" })}`,
    class: ["chip", (status || "") === value ? "active" : null],
    "aria-current": (status || "") === value ? "page" : null,
  }, label);
  const toggle = h("a", {
    href: `#/runs${qs({ status, tag, archived: archived ? "" : "true" })}`, class: ["chip", "archived-toggle", archived ? "active" : null],
    title: archived ? "leave archived runs out again" : "list archived runs too", dataset: { toggle: "archived" },
  }, archived ? "archived shown" : "show archived");
  const tagged = tag ? h("a", { href: `#/runs${qs({ status, archived: archived ? "true" : "" })}`, class: "chip active",
    title: "show runs of every tag", dataset: { filter: "tag" } }, `tag: ${tag} ×`) : null;
  return h("nav", { class: "filters", "aria-label": "Filter by status" },
    link("", "all"), STATUSES.map((st) => link(st, st)), tagged, toggle);
}

function emptyState({ status, tag, archived }) {
  if (status || tag) {
    const what = [status ? `status “${status}”` : null, tag ? `tag “${tag}”` : null].filter(Boolean).join(" and ");
    return empty(`No run has ${what}${archived ? "" : " (archived runs are left out: “show archived” lists them)"}.`,
      h("p", {}, h("a", { href: "#/runs" }, "Show all runs.")));
  }
  return empty("No runs yet. Start an optimisation run against this server:",
    command(`modgait optimise ${serverArgs()} --robot quadruped --controller cpg --algorithm ga --budget 2000`),
    h("p", {}, "and give it workers (on this or any other machine):"),
    command(workerCommand()),
    h("p", { class: "muted" }, "Or try everything at once on this machine with ", h("code", {}, "modgait demo"), "."));
}

export async function render(ctx, _args, query) {
  const status = query.get("status") || "";
  const tag = query.get("tag") || "";
  const archived = query.get("archived") === "true";
  const filter = { status, tag, archived };
  const cursor = query.get("cursor") || "";
  const key = JSON.stringify([status, tag, archived]);
  const stack = back.get(key) || [];
  if (!cursor) stack.length = 0;
  back.set(key, stack);

  const tbody = h("tbody");
  const table = h("table", { class: "table runs-table" },
    h("thead", {}, h("tr", {}, ["Run", "Status", "Robot", "Controller", "Algorithm", "Progress", "Best fitness", "Age"]
      .map((c) => h("th", { scope: "col", class: c === "Best fitness" ? "num" : null }, c)))),
    tbody);
  const body = h("div", { class: "runs-body" });
  const pager = h("div", { class: "pager" });
  const notice = h("div");
  replace(ctx.root,
    h("div", { class: "page-head" }, h("h1", {}, "Runs"), filters(filter)),
    notice, body, pager);

  const go = (c) => {
    const q = qs({ status, tag, archived: archived ? "true" : "", cursor: c });
    location.hash = `#/runs${q}`;
  };

  await ctx.every(POLL_MS, async () => {
    let page;
    try {
      page = await api(`/runs${qs({ status, tag, archived: archived ? "true" : "", limit: PAGE_SIZE, cursor })}`, { signal: ctx.signal });
    } catch (err) {
      if (err.name === "AbortError") throw err;
      replace(notice, errorBox(err, "Could not load the runs"));
      return true;
    }
    replace(notice);
    if (page.runs.length === 0 && !cursor) {
      replace(body, emptyState(filter));
    } else {
      const found = await umbrellasOf(page.runs, ctx.signal);
      replace(tbody, page.runs.map((run) => row(run, found.get(run.id))));
      if (!body.contains(table)) replace(body, h("div", { class: "table-wrap" }, table));
    }
    const prev = stack.length || cursor
      ? h("button", { type: "button", class: "btn", onclick: () => {
        const c = stack.pop() || "";
        go(c);
      } }, "← Previous")
      : null;
    const next = page.next_cursor
      ? h("button", { type: "button", class: "btn", onclick: () => {
        stack.push(cursor);
        go(page.next_cursor);
      } }, "Next →")
      : null;
    replace(pager, prev, next, page.runs.length === 0 ? null
      : h("span", { class: "muted" }, `${page.runs.length} run${page.runs.length === 1 ? "" : "s"} on this page`));
    return true; // new runs and progress keep arriving; one small request every few seconds
  });
}
