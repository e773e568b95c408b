// Evaluation: one parameter vector with each of its trials (seed, worker, metrics, track).

import { api, enc } from "../api.js";
import { TRACKS_FRAME } from "../charts.js";
import { card, empty, h, replace } from "../dom.js";
import * as fmt from "../format.js";
import * as parts from "./parts.js";
import { statusBadge } from "./runs.js";

const POLL_MS = 2000;

function paramsTable(params, run) {
  const names = fmt.parameterNames(run, params.length);
  return h("div", { class: "table-wrap" }, h("table", { class: "table params-table" },
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "parameter"), h("th", { scope: "col", class: "num" }, "value"),
      h("th", { scope: "col" }, "in [-1, 1]"), h("th", { scope: "col" }, "maps to"))),
    h("tbody", {}, params.map((v, i) => h("tr", { dataset: { parameter: names[i].name } },
      h("td", {}, h("code", {}, names[i].name)), h("td", { class: "num" }, v.toFixed(4)),
      h("td", {}, h("meter", { min: -1, max: 1, value: v, "aria-label": names[i].name })),
      h("td", { class: "muted" }, names[i].unit || "—"))))));
}

function trialsTable(ev, aggregate) {
  return h("div", { class: "table-wrap" }, h("table", { class: "table trials-table" },
    h("thead", {}, h("tr", {}, ["Trial", "Seed", "Status", "Fitness", "Worker", "Attempts", "Started", "Finished"]
      .map((c) => h("th", { scope: "col", class: c === "Fitness" ? "num" : null }, c)))),
    h("tbody", {}, (ev.trials || []).map((t) => h("tr", {},
      h("td", { "data-label": "Trial" }, String(t.trial)),
      h("td", { "data-label": "Seed" }, String(t.seed)),
      h("td", { "data-label": "Status" }, statusBadge(t.status)),
      h("td", { "data-label": "Fitness", class: "num" }, fmt.fitness(t.fitness),
        t.fitness !== null && t.fitness === ev.fitness && aggregate !== "mean"
          ? h("span", { class: "badge agg", title: `this trial's fitness is the evaluation's (${aggregate})` }, aggregate)
          : null),
      h("td", { "data-label": "Worker" }, t.worker_id || "—"),
      h("td", { "data-label": "Attempts" }, String(t.attempts ?? "—")),
      h("td", { "data-label": "Started", title: t.started_at || "" }, t.started_at ? fmt.localTime(t.started_at) : "—"),
      h("td", { "data-label": "Finished", title: t.finished_at || "" }, t.finished_at ? fmt.localTime(t.finished_at) : "—"))))));
}

function metricValue(v) {
  if (typeof v === "number") return Number.isInteger(v) ? String(v) : fmt.fixed(v, 4);
  if (v === null || v === undefined) return "—";
  if (typeof v === "object") return JSON.stringify(v);
  return String(v);
}

// One row per metric, one column per trial; the path is drawn, not listed.
function metricsTable(ev) {
  const trials = ev.trials || [];
  const keys = [...new Set(trials.flatMap((t) => Object.keys(t.metrics || {})))].filter((k) => k !== "path").sort();
  if (keys.length === 0) return empty("No metrics were reported for these trials yet.");
  return h("div", { class: "table-wrap" }, h("table", { class: "table metrics-table" },
    h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "metric"),
      trials.map((t) => h("th", { scope: "col", class: "num" }, `trial ${t.trial}`)))),
    h("tbody", {}, keys.map((k) => h("tr", {}, h("th", { scope: "row" }, k),
      trials.map((t) => h("td", { class: "num" }, metricValue((t.metrics || {})[k]))))))));
}

// The servo's load in each trial (sim/physics/servos.py): how much power its joints drew and
// how often a joint was at the servo's speed or torque limit.
const SERVO_METRICS = [
  ["joint_power_peak_w", "peak joint power", (v) => `${fmt.fixed(v, 2)} W`],
  ["joint_power_mean_w", "mean joint power", (v) => `${fmt.fixed(v, 2)} W`],
  ["speed_limit_frac", "ticks with a joint at its top speed", (v) => `${fmt.fixed(100 * v, 1)} %`],
  ["torque_limit_frac", "ticks with a joint at its torque limit", (v) => `${fmt.fixed(100 * v, 1)} %`],
];
const SERVO_MODELS = {
  envelope: "a real servo's torque-speed envelope (its joint power peaks at stall torque × no-load speed / 4)",
  position: "the idealised motor: full torque at any speed up to its cap",
  pid: "the report's PID servo",
};

function servoTable(ev, servo) {
  const trials = ev.trials || [];
  const shown = SERVO_METRICS.filter(([k]) => trials.some((t) => typeof (t.metrics || {})[k] === "number"));
  if (shown.length === 0) return empty("These trials reported no servo metrics (simulated before they existed).");
  return h("div", {},
    h("p", { class: "muted" }, `Servo: ${servo}, ${SERVO_MODELS[servo] || "a servo model of a plugin"}.`),
    h("div", { class: "table-wrap" }, h("table", { class: "table servo-table" },
      h("thead", {}, h("tr", {}, h("th", { scope: "col" }, "servo"),
        trials.map((t) => h("th", { scope: "col", class: "num" }, `trial ${t.trial}`)))),
      h("tbody", {}, shown.map(([k, label, show]) => h("tr", { dataset: { metric: k } }, h("th", { scope: "row" }, label),
        trials.map((t) => {
          const v = (t.metrics || {})[k];
          return h("td", { class: "num" }, typeof v === "number" ? show(v) : "—");
        })))))));
}

export async function render(ctx, [evaluationId]) {
  const opts = { signal: ctx.signal };
  let ev = await api(`/evaluations/${enc(evaluationId)}`, opts);
  const run = await api(`/runs/${enc(ev.run_id)}`, opts);

  const head = h("div", { class: "page-head" });
  const summary = card(null);
  const trials = card("Trials");
  const metrics = card("Trial metrics");
  const servo = card("Servo load");
  const track = card("Ground tracks");
  const params = card("Parameters");
  trials.classList.add("span-2");
  const locomotion = run.problem?.kind !== "benchmark";
  replace(ctx.root, head, summary, h("div", { class: "grid" }, trials, track, ...(locomotion ? [servo] : []), metrics, params));
  let unmount = null;
  ctx.onClose(() => unmount && unmount());

  const draw = () => {
    replace(head, h("div", {},
      h("p", { class: "crumbs" }, h("a", { href: "#/runs" }, "Runs"), " / ",
        h("a", { href: `#/runs/${enc(run.id)}` }, run.name || run.id), " / evaluation"),
      h("h1", {}, `Evaluation ${ev.index} of generation ${ev.generation} `, statusBadge(ev.status))));
    replace(summary.body, h("div", { class: "stats" },
      ev.status === "pruned"
        ? h("div", { class: "stat stat-wide" }, h("span", { class: "stat-value", dataset: { bound: ev.upper_bound ?? "" } },
          `≤ ${fmt.fitness(ev.upper_bound)}`),
        h("span", { class: "stat-label" }, `upper bound, not a fitness: a trial scored below ${fmt.fitness(ev.prune_below)}, so the others were skipped`))
        : h("div", { class: "stat stat-wide" }, h("span", { class: "stat-value", dataset: { fitness: ev.fitness ?? "" } }, fmt.fitness(ev.fitness)),
          h("span", { class: "stat-label" }, `fitness (${run.aggregate} of ${(ev.trials || []).length} trials)`)),
      h("div", { class: "stat" }, h("span", { class: "stat-value" }, String(ev.generation)), h("span", { class: "stat-label" }, "generation")),
      h("div", { class: "stat" }, h("span", { class: "stat-value" }, String(ev.index)), h("span", { class: "stat-label" }, "index")),
      h("div", { class: "stat stat-wide" }, h("span", { class: "stat-value stat-small" }, ev.id), h("span", { class: "stat-label" }, "evaluation id"))));
    replace(trials.body, trialsTable(ev, run.aggregate));
    replace(metrics.body, metricsTable(ev));
    if (locomotion) replace(servo.body, servoTable(ev, run.problem?.sim?.servo || "position"));
    replace(params.body, h("p", { class: "muted" }, `${ev.params.length} values; the controller maps each from [-1, 1] to a physical value in the unit shown (docs/sim.md).`),
      paramsTable(ev.params, run),
      h("details", {}, h("summary", {}, "As JSON"), h("pre", { class: "json" }, JSON.stringify(ev.params))));
    if (unmount) unmount();
    unmount = null;
    if (run.problem?.kind === "benchmark") {
      replace(track.body, empty("Benchmark functions have no robot, so there is no ground track."));
      return;
    }
    const target = h("div", { class: "chart-host" });
    replace(track.body, target);
    // one colour per trial here: the point is to compare the trials of one vector
    const perTrial = (ev.trials || []).map((t) => ({ trials: [t], fitness: t.fitness, trial: t.trial }));
    unmount = parts.groundTracks(target, perTrial, (x) => `trial ${x.trial} · ${fmt.fitness(x.fitness)}`,
      `${TRACKS_FRAME}; hollow dot = start, filled dot = end; + = origin.`);
    if (unmount === null) replace(track.body, empty("No trial has reported a ground track (metrics.path) yet."));
  };
  draw();
  await ctx.every(POLL_MS, async () => {
    if (["done", "failed", "pruned", "cancelled"].includes(ev.status)) return false;
    ev = await api(`/evaluations/${enc(evaluationId)}`, opts);
    draw();
    return true;
  });
}
