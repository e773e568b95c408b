// Runs: every run, newest first, filterable by status and tag (archived runs on request),
// paged with the API's cursors.

import { api, hasToken, qs } from "../api.js";
import { command, empty, errorBox, h, replace } from "../dom.js";
import * as fmt from "../format.js";
import { tagChips } from "./labels.js";

const STATUSES = ["running", "created", "finished", "cancelled", "failed"];
const PAGE_SIZE = 50;
const POLL_MS = 5000;

// Cursors of the pages before the current one, per status filter, for "Previous".
const back = new Map();

export function statusBadge(status) {
  return h("span", { class: ["badge", `status-${status}`] }, status);
}

export function progressBar(run) {
  const p = fmt.progress(run);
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

function row(run) {
  const href = `#/runs/${encodeURIComponent(run.id)}`;
  const cells = [
    ["Run", [h("a", { href, class: "run-name" }, run.name || run.id),
      run.archived ? [" ", h("span", { class: "badge archived" }, "archived")] : null,
      run.tags && run.tags.length ? h("span", { class: "run-tags" }, tagChips(run.tags)) : null]],
    ["Status", statusBadge(run.status)],
    ["Robot", fmt.robot(run.problem)],
    ["Controller", fmt.controller(run.problem)],
    ["Algorithm", fmt.algorithm(run)],
    ["Progress", progressBar(run)],
    ["Best fitness", h("span", { class: "num", dataset: { fitness: run.best ? run.best.fitness : "" } },
      fmt.fitness(run.best ? run.best.fitness : null),
      !run.best && (run.counts?.failed || 0) > 0
        ? h("span", { class: "badge status-failed", title: "no evaluation succeeded: the run page says why" }, "all failed") : null)],
    ["Age", h("span", { title: fmt.localTime(run.created_at) }, fmt.ago(run.created_at))],
  ];
  const tr = h("tr", { class: "clickable", dataset: { runId: run.id } },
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
      replace(tbody, page.runs.map(row));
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
