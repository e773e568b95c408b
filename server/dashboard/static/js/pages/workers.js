// Workers: each worker that ever claimed a job, alive or not, with its current job.

import { api, enc, qs } from "../api.js";
import { command, empty, errorBox, h, replace } from "../dom.js";
import * as fmt from "../format.js";
import { workerCommand } from "./runs.js";

const POLL_MS = 5000;
const RUNS_SCANNED = 10;

// A worker record names one job it holds (`current_job`, a job id) and how many it holds
// (`running_jobs`). To say which run and evaluation that is, the running trials of the
// running runs are looked up (they carry job ids), only while some worker is busy.
async function runningTrials(signal) {
  const byJob = new Map();
  const runs = (await api(`/runs${qs({ status: "running", limit: RUNS_SCANNED })}`, { signal })).runs;
  const pages = await Promise.all(runs.map((r) =>
    api(`/runs/${enc(r.id)}/evaluations${qs({ status: "running", limit: 200 })}`, { signal })
      .then((p) => ({ run: r, evaluations: p.evaluations }))));
  for (const { run, evaluations } of pages) {
    for (const ev of evaluations) {
      for (const t of ev.trials || []) {
        if (t.status === "running" && t.job_id) {
          byJob.set(t.job_id, { run, evaluation: ev, trial: t.trial });
        }
      }
    }
  }
  return byJob;
}

function jobCell(w, byJob) {
  if (!w.alive) return h("span", { class: "muted" }, "—");
  if (!w.current_job) return h("span", { class: "muted" }, "idle");
  const more = (w.running_jobs || 1) > 1 ? h("span", { class: "muted" }, ` (+${w.running_jobs - 1} more)`) : null;
  const where = byJob.get(w.current_job);
  if (!where) return h("span", {}, h("code", {}, w.current_job), more);
  const label = `${where.run.name || where.run.id} · gen ${where.evaluation.generation} · eval ${where.evaluation.index} · trial ${where.trial}`;
  return h("span", {}, h("a", { href: `#/evaluations/${enc(where.evaluation.id)}`, class: "job-link" }, label), more);
}

function row(w, byJob) {
  return h("tr", { dataset: { workerId: w.worker_id } },
    h("td", { "data-label": "Worker" }, h("span", { class: ["dot", w.alive ? "alive" : "dead"], "aria-hidden": "true" }),
      h("code", {}, w.worker_id)),
    h("td", { "data-label": "State", title: w.exited_at ? `said it stops at ${fmt.localTime(w.exited_at)}` : "" },
      w.alive ? "alive" : w.exited_at ? "exited" : "gone"),
    h("td", { "data-label": "Host" }, w.host || "—"),
    h("td", { "data-label": "Last seen", title: fmt.localTime(w.last_seen) }, fmt.ago(w.last_seen)),
    h("td", { "data-label": "Jobs done", class: "num" }, fmt.int(w.jobs_done)),
    h("td", { "data-label": "Jobs failed", class: ["num", w.jobs_failed ? "bad" : null] }, fmt.int(w.jobs_failed)),
    h("td", { "data-label": "Current job" }, jobCell(w, byJob)));
}

// Runs whose work waits because no live worker has their plugins (the server lists them).
function waitingBox(waiting) {
  return h("div", { class: "notice warn waiting-runs", role: "status" },
    h("p", {}, h("strong", {}, "Jobs waiting: "), "no live worker has the plugins these runs need. Install the plugin package on some workers (",
      h("code", {}, "modgait plugins"), " lists what a host has) and restart them."),
    h("ul", {}, waiting.map((r) => h("li", { dataset: { runId: r.run_id } },
      h("a", { href: `#/runs/${enc(r.run_id)}` }, r.name || r.run_id),
      ` — ${fmt.int(r.pending)} evaluations waiting; needs `,
      ...r.requires.map((p, i) => h("code", { class: r.missing.includes(p) ? "bad" : null }, (i ? ", " : "") + p)),
      r.missing.length ? ` (no live worker has ${r.missing.join(", ")})` : " (no live worker has all of them)"))));
}

export async function render(ctx) {
  const notice = h("div");
  const body = h("div");
  const foot = h("p", { class: "muted" });
  replace(ctx.root, h("div", { class: "page-head" }, h("h1", {}, "Workers")), notice, body, foot);
  await ctx.every(POLL_MS, async () => {
    let workers, waiting;
    try {
      ({ workers, waiting = [] } = await api("/workers", { signal: ctx.signal }));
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
    let byJob = new Map();
    if (workers.some((w) => w.alive && w.current_job)) {
      try {
        byJob = await runningTrials(ctx.signal);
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
      h("tbody", {}, workers.map((w) => row(w, byJob))))));
    replace(foot, `${alive} of ${workers.length} workers alive. More workers: `, h("code", {}, workerCommand()));
    if (waiting.length) body.prepend(waitingBox(waiting));
    if (alive === 0) body.prepend(empty("No worker is alive right now; pending jobs wait until one starts:", command(workerCommand())));
    return true;
  });
}
