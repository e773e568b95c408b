// Workers: each worker that ever claimed a job, alive or not, with its current job.

import { api, enc, qs } from "../api.js";
import { command, empty, errorBox, h, replace } from "../dom.js";
import * as fmt from "../format.js";
import { workerCommand } from "./runs.js";

const POLL_MS = 5000;
const RUNS_SCANNED = 10;

// The server's worker records may carry the job(s) a worker holds; when they do not,
// the running trials of the running runs say who works on what.
function serverJobs(w) {
  if (Array.isArray(w.current_jobs)) return w.current_jobs;
  if (w.current_job) return [w.current_job];
  return null;
}

async function runningTrials(signal) {
  const byWorker = new Map();
  const runs = (await api(`/runs${qs({ status: "running", limit: RUNS_SCANNED })}`, { signal })).runs;
  const pages = await Promise.all(runs.map((r) =>
    api(`/runs/${enc(r.id)}/evaluations${qs({ status: "running", limit: 200 })}`, { signal })
      .then((p) => ({ run: r, evaluations: p.evaluations }))));
  for (const { run, evaluations } of pages) {
    for (const ev of evaluations) {
      for (const t of ev.trials || []) {
        if (t.status !== "running" || !t.worker_id) continue;
        if (!byWorker.has(t.worker_id)) byWorker.set(t.worker_id, []);
        byWorker.get(t.worker_id).push({ run_id: run.id, run_name: run.name, evaluation_id: ev.id, trial: t.trial });
      }
    }
  }
  return byWorker;
}

function jobCell(jobs) {
  if (!jobs || jobs.length === 0) return h("span", { class: "muted" }, "idle");
  return h("ul", { class: "jobs" }, jobs.map((j) => h("li", {},
    j.evaluation_id
      ? h("a", { href: `#/evaluations/${enc(j.evaluation_id)}` }, `${j.run_name || j.run_id || "run"} · trial ${j.trial ?? "?"}`)
      : h("span", {}, j.job_id || JSON.stringify(j)))));
}

function row(w, jobs) {
  return h("tr", { dataset: { workerId: w.worker_id } },
    h("td", { "data-label": "Worker" }, h("span", { class: ["dot", w.alive ? "alive" : "dead"], "aria-hidden": "true" }),
      h("code", {}, w.worker_id)),
    h("td", { "data-label": "State" }, w.alive ? "alive" : "gone"),
    h("td", { "data-label": "Host" }, w.host || "—"),
    h("td", { "data-label": "Last seen", title: fmt.localTime(w.last_seen) }, fmt.ago(w.last_seen)),
    h("td", { "data-label": "Jobs done", class: "num" }, fmt.int(w.jobs_done)),
    h("td", { "data-label": "Jobs failed", class: ["num", w.jobs_failed ? "bad" : null] }, fmt.int(w.jobs_failed)),
    h("td", { "data-label": "Current job" }, w.alive ? jobCell(jobs) : h("span", { class: "muted" }, "—")));
}

export async function render(ctx) {
  const notice = h("div");
  const body = h("div");
  const foot = h("p", { class: "muted" });
  replace(ctx.root, h("div", { class: "page-head" }, h("h1", {}, "Workers")), notice, body, foot);
  await ctx.every(POLL_MS, async () => {
    let workers;
    try {
      workers = (await api("/workers", { signal: ctx.signal })).workers;
    } catch (err) {
      if (err.name === "AbortError") throw err;
      replace(notice, errorBox(err, "Could not load the workers"));
      return true;
    }
    replace(notice);
    if (workers.length === 0) {
      replace(body, empty("No worker has connected to this server yet. Start one on any machine that can reach it:",
        command(workerCommand()),
        h("p", { class: "muted" }, "Each worker runs one process per core by default (", h("code", {}, "--procs N"), " to change it).")));
      replace(foot);
      return true;
    }
    let derived = new Map();
    if (workers.some((w) => w.alive && serverJobs(w) === null)) {
      try {
        derived = await runningTrials(ctx.signal);
      } catch (err) {
        if (err.name === "AbortError") throw err;
        replace(notice, errorBox(err, "Could not find the workers' current jobs"));
      }
    }
    // alive first, then most recently seen
    workers.sort((a, b) => (b.alive - a.alive) || ((fmt.parseTime(b.last_seen) || 0) - (fmt.parseTime(a.last_seen) || 0)));
    const alive = workers.filter((w) => w.alive).length;
    replace(body, h("div", { class: "table-wrap" }, h("table", { class: "table workers-table" },
      h("thead", {}, h("tr", {}, ["Worker", "State", "Host", "Last seen", "Jobs done", "Jobs failed", "Current job"]
        .map((c) => h("th", { scope: "col", class: c.startsWith("Jobs") ? "num" : null }, c)))),
      h("tbody", {}, workers.map((w) => row(w, serverJobs(w) ?? derived.get(w.worker_id)))))));
    replace(foot, `${alive} of ${workers.length} workers alive. More workers: `, h("code", {}, workerCommand()));
    if (alive === 0) body.prepend(empty("No worker is alive right now; pending jobs wait until one starts:", command(workerCommand())));
    return true;
  });
}
