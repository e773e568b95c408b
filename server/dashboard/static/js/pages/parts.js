// Pieces of the run and evaluation pages: settings list, counts, charts, tables.

import { PALETTE, TRACKS_FRAME, histogram, lineChart, mount, scatter, tracks } from "../charts.js";
import { command, empty, h } from "../dom.js";
import * as fmt from "../format.js";

// Nested settings as "a.b: value" rows, so any problem or algorithm option shows up.
function flatten(obj, prefix = "", out = []) {
  for (const [k, v] of Object.entries(obj || {})) {
    const key = prefix ? `${prefix}.${k}` : k;
    if (v && typeof v === "object" && !Array.isArray(v)) flatten(v, key, out);
    else if (typeof v === "number" && !Number.isInteger(v)) out.push([key, String(Number(v.toPrecision(6)))]);
    else out.push([key, Array.isArray(v) ? JSON.stringify(v) : v === null ? "—" : String(v)]);
  }
  return out;
}

function dl(rows) {
  return h("dl", { class: "kv" }, rows.map(([k, v]) => [h("dt", {}, k), h("dd", {}, v)]));
}

export function settings(run) {
  const problem = flatten(run.problem).filter(([k]) => k !== "kind" && k !== "dimension");
  const algo = flatten((run.algorithm && run.algorithm.options) || {});
  const budget = flatten(run.budget || {}).filter(([, v]) => v !== "—");
  return h("div", { class: "settings" },
    h("h3", {}, `Problem: ${run.problem ? run.problem.kind : "?"}`),
    dl([["dimension", String(run.dimension)], ...problem]),
    h("h3", {}, `Algorithm: ${fmt.algorithm(run)}`),
    algo.length ? dl(algo) : h("p", { class: "muted" }, "default options"),
    h("h3", {}, "Evaluation"),
    dl([["trials", String(run.trials)], ["aggregate", run.aggregate], ["seed", String(run.seed)], ...budget]),
    h("details", {}, h("summary", {}, "Run as JSON"),
      h("pre", { class: "json" }, JSON.stringify({ problem: run.problem, algorithm: run.algorithm, budget: run.budget }, null, 2))));
}

export function counts(run) {
  const c = run.counts || {};
  const stat = (label, value, cls) => h("div", { class: ["stat", cls] },
    h("span", { class: "stat-value", dataset: { count: label } }, fmt.int(value)), h("span", { class: "stat-label" }, label));
  const p = fmt.progress(run);
  return h("div", { class: "stats" },
    stat("pending", c.pending || 0, "st-pending"),
    stat("running", c.running || 0, "st-running"),
    stat("done", c.done || 0, "st-done"),
    stat("failed", c.failed || 0, "st-failed"),
    // only in runs that prune (docs/optimisers.md, "Pruning"): a pruned evaluation has no fitness
    ...(c.pruned ? [stat("pruned", c.pruned, "st-pruned")] : []),
    h("div", { class: "stat" }, h("span", { class: "stat-value" }, String(run.generation ?? 0)), h("span", { class: "stat-label" }, "generation")),
    h("div", { class: "stat stat-wide" }, h("span", { class: "stat-value" }, p.label), h("span", { class: "stat-label" }, "progress (evaluations)")),
    h("div", { class: "stat stat-wide" },
      h("span", { class: "stat-value", id: "best-fitness", dataset: { fitness: run.best ? run.best.fitness : "" } },
        fmt.fitness(run.best ? run.best.fitness : null)),
      h("span", { class: "stat-label" }, "best fitness")));
}

// An umbrella run's counts are its body runs' (it has no evaluations of its own): how many
// have finished and are learning, the evaluations they used of its budget, the best score.
export function umbrellaCounts(run, { finished, learning, evaluations, best }) {
  const stat = (label, value, cls = null) => h("div", { class: ["stat", cls] },
    h("span", { class: "stat-value", dataset: { count: label } }, value), h("span", { class: "stat-label" }, label));
  const p = fmt.progress(run, evaluations);
  return h("div", { class: "stats umbrella-counts" },
    stat("body runs finished", fmt.int(finished), "st-done"),
    stat("body runs learning", fmt.int(learning), "st-running"),
    h("div", { class: "stat stat-wide" }, h("span", { class: "stat-value" }, p.label),
      h("span", { class: "stat-label" }, "progress (body runs' evaluations)")),
    h("div", { class: "stat stat-wide" },
      h("span", { class: "stat-value", id: "best-fitness", dataset: { fitness: best ?? "" } }, fmt.fitness(best)),
      h("span", { class: "stat-label" }, "best body run's fitness")));
}

export function learningCurve(target, generations, unit = null) {
  const pts = (key) => generations.map((g) => ({ x: g.generation, y: g[key] }));
  const byGen = new Map(generations.map((g) => [g.generation, g]));
  const series = [
    { key: "best", label: "best of generation", color: PALETTE[0], points: pts("best"), dots: true },
    { key: "mean", label: "mean", color: PALETTE[1], points: pts("mean"), dots: true, width: 1.5 },
    { key: "best_so_far", label: "best so far", color: PALETTE[2], points: pts("best_so_far"), step: true, dash: "6 3" },
  ];
  const tooltip = (x) => {
    const g = byGen.get(x);
    if (!g) return [];
    return [h("strong", {}, `generation ${g.generation}`), h("br"),
      `${fmt.int(g.evaluations)} evaluations`, h("br"),
      `best ${fmt.fitness(g.best)} · mean ${fmt.fitness(g.mean)}`, h("br"),
      `median ${fmt.fitness(g.median)} · worst ${fmt.fitness(g.worst)}`, h("br"),
      `best so far ${fmt.fitness(g.best_so_far)}`];
  };
  return mount(target, (w) => lineChart(w, { series, xLabel: "generation", yLabel: fmt.withUnit("fitness", unit), tooltip,
    height: w < 500 ? 240 : 300 }));
}

// A multi-objective run's front (GET /runs/{id}/front): objective `xi` against `yi`.
export function paretoFront(target, front, xi, yi) {
  const o = front.objectives;
  const points = front.points.map((p) => ({ x: p.fitnesses[xi], y: p.fitnesses[yi], front: p.front,
    label: `evaluation ${p.index} (generation ${p.generation})${p.front ? ", on the front" : ""}: `
      + o.map((obj, k) => `${obj.name} ${fmt.fitness(p.fitnesses[k])}`).join(", ") }));
  return mount(target, (w) => scatter(w, points, { xLabel: fmt.withUnit(o[xi].name, o[xi].unit),
    yLabel: fmt.withUnit(o[yi].name, o[yi].unit), height: w < 500 ? 260 : 320 }));
}

export function distribution(target, values, unit = null) {
  return mount(target, (w) => histogram(w, values, { xLabel: fmt.withUnit("fitness", unit), height: w < 500 ? 200 : 240 }));
}

// A trial's path ([[t, x, y], ...] in world axes, relative to the settled start) turned by
// -headingRad into the robot's start frame, [[t, forward, left], ...]: the start heading is
// random per trial, so only in this frame does "forward" point the same way for every track.
export function startFrame(path, headingRad) {
  const a = Number.isFinite(headingRad) ? headingRad : 0;
  const c = Math.cos(a);
  const sn = Math.sin(a);
  return path.map((p) => (Array.isArray(p) && p.length >= 3 ? [p[0], c * p[1] + sn * p[2], -sn * p[1] + c * p[2]] : p));
}

function trialTrack(t) {
  const m = t.metrics || {};
  return Array.isArray(m.path) ? startFrame(m.path, m.initial_heading_rad) : [];
}

// Ground tracks of the given evaluations' trials (`metrics.path`), one colour each.
export function groundTracks(target, evaluations, labelOf, caption) {
  const traces = evaluations.map((ev, i) => ({
    label: labelOf(ev, i),
    color: PALETTE[i % PALETTE.length],
    paths: (ev.trials || []).map(trialTrack),
  })).filter((tr) => tr.paths.some((p) => p.length > 0));
  if (traces.length === 0) return null;
  return mount(target, (w) => tracks(w, traces, { maxHeight: w < 500 ? 360 : 440, caption }));
}

export function trialsCell(ev) {
  return h("ul", { class: "trials" }, (ev.trials || []).map((t) =>
    h("li", {}, h("span", { class: "num" }, fmt.fitness(t.fitness)),
      h("span", { class: "muted" }, ` seed ${t.seed}`),
      t.status !== "done" ? h("span", { class: ["badge", `status-${t.status}`] }, t.status) : null)));
}

export function workersOf(ev) {
  const ids = [...new Set((ev.trials || []).map((t) => t.worker_id).filter(Boolean))];
  return ids.length ? ids.join(", ") : "—";
}

export function bestTable(evaluations, run) {
  const rows = evaluations.map((ev, i) => {
    const href = `#/evaluations/${encodeURIComponent(ev.id)}`;
    const tr = h("tr", { class: "clickable", dataset: { evaluationId: ev.id } },
      h("td", { "data-label": "#" }, h("a", { href }, String(i + 1))),
      h("td", { "data-label": "Fitness", class: "num" },
        h("span", { class: "fitness", dataset: { fitness: ev.fitness } }, fmt.fitness(ev.fitness))),
      h("td", { "data-label": "Trials (fitness, seed)" }, trialsCell(ev)),
      h("td", { "data-label": "Params", class: "params", title: fmt.namedParams(run, ev.params) },
        h("code", {}, fmt.params(ev.params)), h("span", { class: "muted" }, ` ${(ev.params || []).length} values`)),
      h("td", { "data-label": "Worker", class: "worker" }, workersOf(ev)),
      h("td", { "data-label": "Gen / index", class: "num" }, `${ev.generation} / ${ev.index}`));
    tr.addEventListener("click", (e) => {
      if (!e.target.closest("a")) location.hash = href;
    });
    return tr;
  });
  return h("div", { class: "table-wrap" }, h("table", { class: "table best-table" },
    h("thead", {}, h("tr", {}, ["#", "Fitness", "Trials (fitness, seed)", "Params", "Worker", "Gen / index"]
      .map((c) => h("th", { scope: "col", class: ["Fitness", "Gen / index"].includes(c) ? "num" : null }, c)))),
    h("tbody", {}, rows)));
}

// A run's held-out validations: each vector's training fitness beside its held-out score.
export function validations(list) {
  const rows = list.flatMap((v) => v.vectors.map((x) => h("tr", { dataset: { validationId: v.id, rank: String(x.rank), score: x.score ?? "" } },
    h("td", { "data-label": "#", class: "num" }, String(x.rank)),
    h("td", { "data-label": "Evaluation" }, h("a", { href: `#/evaluations/${encodeURIComponent(x.evaluation_id)}` }, `index ${x.index}`)),
    h("td", { "data-label": "Training", class: "num" }, fmt.fitness(x.fitness)),
    h("td", { "data-label": "Held-out", class: "num" }, h("strong", {}, fmt.fitness(x.score))),
    h("td", { "data-label": "Held-out evaluations" }, x.scores.map(fmt.fitness).join(" · ")),
    h("td", { "data-label": "Trials", class: "num" }, `${v.trials} (seed ${v.seed})`
      + (v.problem_patch && Object.keys(v.problem_patch).length ? `, problem patched with ${JSON.stringify(v.problem_patch)}` : "")),
    h("td", { "data-label": "Status" }, h("a", { href: `#/runs/${encodeURIComponent(v.id)}` }, x.status)))));
  return h("div", {}, h("div", { class: "table-wrap" }, h("table", { class: "table validation-table" },
    h("thead", {}, h("tr", {}, ["#", "Evaluation", "Training", "Held-out", "Held-out evaluations", "Trials", "Status"]
      .map((c) => h("th", { scope: "col", class: ["#", "Training", "Held-out", "Trials"].includes(c) ? "num" : null }, c)))),
    h("tbody", {}, rows))),
  h("p", { class: "muted" }, "Held-out: the mean of fresh evaluations on trial seeds no optimisation used, each scored like the run's own."));
}

// Why evaluations failed (GET /runs/{id}/failures): each first error line with its counts.
export function failures(report) {
  const errors = report.errors || [];
  const scope = report.examined < report.failed
    ? ` (counted over the first ${fmt.int(report.examined)} of ${fmt.int(report.failed)} failed evaluations)` : "";
  return [
    h("div", { class: "table-wrap" }, h("table", { class: "table failures-table" },
      h("thead", {}, h("tr", {}, ["Error (first line)", "Trials", "Evaluations", "Example"]
        .map((c) => h("th", { scope: "col", class: ["Trials", "Evaluations"].includes(c) ? "num" : null }, c)))),
      h("tbody", {}, errors.map((e) => h("tr", {},
        h("td", { "data-label": "Error" }, h("code", { class: "error-message" }, e.message)),
        h("td", { "data-label": "Trials", class: "num" }, fmt.int(e.trials)),
        h("td", { "data-label": "Evaluations", class: "num" }, fmt.int(e.evaluations)),
        h("td", { "data-label": "Example" }, h("a", { href: `#/evaluations/${encodeURIComponent(e.example_evaluation_id)}` }, "open"))))))),
    h("p", { class: "muted" }, `${fmt.int(report.failed)} failed evaluations${scope}. A trial's full error is on its evaluation's page and in the export's error column.`),
  ];
}

export function waitingForWorkers(run, workerCmd, workersAlive, resumeCmd) {
  const c = run.counts || {};
  if ((c.failed || 0) > 0 && (c.pending || 0) === 0 && (c.running || 0) === 0) {
    return empty(`No evaluation succeeded: ${fmt.int(c.failed)} failed. Why is listed under “Why evaluations failed”.`);
  }
  if (!fmt.LIVE_STATUSES.has(run.status)) {
    return empty(`The run is ${run.status} without a finished evaluation.`);
  }
  if ((c.pending || 0) === 0) {
    return empty("No evaluation has finished yet. The task manager has not posted a generation; is it running?",
      command(resumeCmd));
  }
  const who = workersAlive === null ? "" : workersAlive === 0
    ? "No worker is alive. " : `${workersAlive} worker${workersAlive === 1 ? " is" : "s are"} alive. `;
  return empty(`No evaluation has finished yet: ${fmt.int(c.pending)} pending, ${fmt.int(c.running || 0)} running. ${who}Start workers on any machine:`,
    command(workerCmd));
}
