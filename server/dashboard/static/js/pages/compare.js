// Compare: the learning curves of several runs overlaid, best fitness so far against
// evaluations done (the budget every method spends the same way) or against generations.
//   #/compare?runs=<id>,<id>,...&x=evaluations|generations
//
// Against evaluations the curve is computed here from the runs' evaluations (fields=summary,
// in index order: the order the optimiser asked for them), with the rule of
// protocol/tables.py `learning_curve`: done, failed and pruned evaluations spend budget, the
// best so far is the maximum fitness of the done ones. At most MAX_EVALS evaluations of
// each run are read, so the page stays quick; the table says when a run was cut.

import { api, enc, qs } from "../api.js";
import { PALETTE, lineChart, mount } from "../charts.js";
import { card, empty, errorBox, h, replace } from "../dom.js";
import * as fmt from "../format.js";
import { statusBadge } from "./runs.js";

const PAGE = 1000;
const MAX_EVALS = 20000;
const MAX_RUNS = PALETTE.length;
const PICKER_RUNS = 100;

function parseQuery(query) {
  const ids = (query.get("runs") || "").split(",").map((s) => s.trim()).filter(Boolean);
  const x = query.get("x") === "generations" ? "generations" : "evaluations";
  return { ids: [...new Set(ids)].slice(0, MAX_RUNS), x };
}

function href(ids, x) {
  const parts = [];
  if (ids.length) parts.push(`runs=${ids.map(enc).join(",")}`);
  if (x !== "evaluations") parts.push(`x=${x}`);
  return `#/compare${parts.length ? `?${parts.join("&")}` : ""}`;
}

// Best so far after each evaluation, as the corners of a step line: a point where the
// best changes, and the last evaluation (so the line reaches the run's end).
export function curveByEvaluations(evaluations) {
  const sorted = [...evaluations].sort((a, b) => a.index - b.index);
  const points = [];
  let best = -Infinity;
  let spent = 0;
  for (const ev of sorted) {
    if (ev.status !== "done" && ev.status !== "failed" && ev.status !== "pruned") continue;
    spent += 1;
    if (ev.status === "done" && Number.isFinite(ev.fitness) && ev.fitness > best) {
      best = ev.fitness;
      points.push({ x: spent, y: best });
    }
  }
  const last = points[points.length - 1];
  if (last && last.x !== spent) points.push({ x: spent, y: best });
  return { points, spent, best: Number.isFinite(best) ? best : null };
}

async function loadEvaluations(runId, signal) {
  const out = [];
  let cursor = null;
  do {
    const page = await api(`/runs/${enc(runId)}/evaluations${qs({ sort: "index", limit: PAGE, fields: "summary", cursor })}`,
      { signal });
    out.push(...page.evaluations);
    cursor = page.next_cursor;
  } while (cursor && out.length < MAX_EVALS);
  return { evaluations: out.slice(0, MAX_EVALS), cut: Boolean(cursor) || out.length > MAX_EVALS };
}

// The held-out score of a run's best vector, from its latest done validation on its own problem
// (one on a patched problem, e.g. other ground, is another question; null: none).
async function heldOut(id, signal) {
  const list = (await api(`/runs/${enc(id)}/validations`, { signal })).validations || [];
  const own = (v) => !v.problem_patch || Object.keys(v.problem_patch).length === 0;
  const done = list.filter((v) => v.status === "done" && v.vectors.length && own(v));
  const last = done[done.length - 1];
  return last ? { score: last.vectors[0].score, trials: last.trials } : null;
}

async function loadRun(id, x, signal) {
  const [run, held] = await Promise.all([api(`/runs/${enc(id)}`, { signal }), heldOut(id, signal)]);
  return { held, ...(await loadCurve(run, id, x, signal)) };
}

async function loadCurve(run, id, x, signal) {
  if (x === "generations") {
    const hist = await api(`/runs/${enc(id)}/history`, { signal });
    const gens = hist.generations || [];
    const points = gens.map((g) => ({ x: g.generation, y: g.best_so_far }));
    const last = gens[gens.length - 1];
    return { run, points, spent: gens.reduce((n, g) => n + g.evaluations, 0), best: last ? last.best_so_far : null, cut: false };
  }
  const { evaluations, cut } = await loadEvaluations(id, signal);
  return { run, ...curveByEvaluations(evaluations), cut };
}

// The value of a step curve at x: the last point at or before it.
function valueAt(points, x) {
  let v = null;
  for (const p of points) {
    if (p.x > x) break;
    v = p.y;
  }
  return v;
}

function picker(runs, ids, x) {
  const chosen = new Set(ids);
  const boxes = runs.map((run) => {
    const box = h("input", { type: "checkbox", value: run.id, checked: chosen.has(run.id) || null,
      "aria-label": `compare ${run.name || run.id}` });
    return h("label", { class: "pick" }, box, " ", h("span", { class: "run-name" }, run.name || run.id), " ",
      statusBadge(run.status), h("span", { class: "muted" }, ` ${fmt.algorithm(run)} · ${fmt.robot(run.problem)}`));
  });
  const form = h("form", { class: "picker", onsubmit: (ev) => {
    ev.preventDefault();
    const picked = [...form.querySelectorAll("input[type=checkbox]:checked")].map((b) => b.value);
    location.hash = href(picked.slice(0, MAX_RUNS), x);
  } }, h("div", { class: "pick-list" }, boxes),
  h("button", { type: "submit", class: "btn primary" }, "Compare"),
  h("span", { class: "muted" }, ` up to ${MAX_RUNS} runs`));
  return form;
}

// The warning above the chart when the runs do not solve the same problem: their curves
// are then not comparable (a 10 s distance beside a 4 s drift-penalised one), so say how.
const SHOWN_DIFFERENCES = 6;

function mismatch(differences, loaded) {
  const objective = differences.some((d) => d.key.startsWith("objective"));
  const label = (l) => l.run.name || l.run.id;
  const show = (v) => (v === undefined ? "—" : typeof v === "string" ? v : JSON.stringify(v));
  const items = differences.slice(0, SHOWN_DIFFERENCES).map((d) => h("li", {}, h("code", {}, d.key), ": ",
    d.values.map((v, i) => `${show(v)} (${label(loaded[i])})`).join(" · ")));
  return h("div", { class: "warning", role: "status", dataset: { differences: String(differences.length) } },
    h("strong", {}, objective
      ? "These runs score different objectives: their fitness values are not comparable."
      : "These runs solve different problems: compare their curves with care."),
    h("ul", {}, items),
    differences.length > SHOWN_DIFFERENCES ? h("p", { class: "muted" }, `and ${differences.length - SHOWN_DIFFERENCES} more settings`) : null);
}

export async function render(ctx, _params, query) {
  const { ids, x } = parseQuery(query);
  const opts = { signal: ctx.signal };
  const chartCard = card("Best fitness so far");
  chartCard.classList.add("span-2");
  const tableCard = card("Runs");
  tableCard.classList.add("span-2");
  const pickCard = card("Choose runs");
  pickCard.classList.add("span-2");
  const notice = h("div", { class: "notice" });
  const axisLink = (value, label) => h("a", { href: href(ids, value), class: ["chip", x === value ? "active" : null],
    "aria-current": x === value ? "page" : null, dataset: { axis: value } }, label);
  replace(ctx.root,
    h("div", { class: "page-head" }, h("div", {}, h("p", { class: "crumbs" }, h("a", { href: "#/runs" }, "Runs"), " / compare"),
      h("h1", {}, "Compare runs")),
    h("nav", { class: "filters", "aria-label": "x axis" }, axisLink("evaluations", "per evaluation"), axisLink("generations", "per generation"))),
    notice, h("div", { class: "grid" }, chartCard, tableCard, pickCard));

  const listing = api(`/runs${qs({ limit: PICKER_RUNS })}`, opts).then((page) => {
    replace(pickCard.body, picker(page.runs || [], ids, x));
  }).catch((err) => {
    if (err.name === "AbortError") throw err;
    replace(pickCard.body, errorBox(err, "Could not list the runs"));
  });

  if (ids.length === 0) {
    replace(chartCard.body, empty("Choose two or more runs below to overlay their learning curves."));
    replace(tableCard.body, empty("No run chosen."));
    await listing;
    return;
  }
  replace(chartCard.body, h("p", { class: "muted" }, "Loading…"));
  const results = await Promise.allSettled(ids.map((id) => loadRun(id, x, ctx.signal)));
  if (!ctx.alive) return;
  const loaded = [];
  const failed = [];
  results.forEach((r, i) => (r.status === "fulfilled" ? loaded.push(r.value) : failed.push([ids[i], r.reason])));
  const abort = failed.find(([, e]) => e.name === "AbortError");
  if (abort) throw abort[1];
  const differ = loaded.length > 1 ? fmt.problemDifferences(loaded.map((l) => l.run)) : [];
  replace(notice, failed.map(([id, err]) => errorBox(err, `Run ${id}`)), differ.length ? mismatch(differ, loaded) : null);
  const units = new Set(loaded.map((l) => l.run.fitness_unit || null));
  const unit = units.size === 1 ? [...units][0] : null;

  const series = loaded.map((l, i) => ({ key: l.run.id, label: l.run.name || l.run.id, color: PALETTE[i % PALETTE.length],
    points: l.points, step: true }));
  const xLabel = x === "generations" ? "generation" : "evaluations";
  const drawable = series.filter((sr) => sr.points.length > 0);
  if (drawable.length === 0) {
    replace(chartCard.body, empty("None of these runs has a done evaluation yet."));
  } else {
    const host = h("div", { class: "chart-host", dataset: { axis: x, series: String(drawable.length) } });
    replace(chartCard.body, host);
    const tooltip = (xv) => [h("strong", {}, `${fmt.int(xv)} ${xLabel === "generation" ? "generation" : "evaluations"}`),
      ...drawable.flatMap((sr) => {
        const end = sr.points[sr.points.length - 1].x;
        const note = xv > end ? ` (its last, at ${fmt.int(end)})` : "";
        return [h("br"), `${sr.label}: ${fmt.fitness(valueAt(sr.points, xv))}${note}`];
      })];
    ctx.onClose(mount(host, (w) => lineChart(w, { series: drawable, xLabel,
      yLabel: fmt.withUnit("best fitness so far", unit), tooltip,
      height: w < 500 ? 260 : 340 })));
    chartCard.body.append(h("p", { class: "muted" }, x === "generations"
      ? "Best so far at the end of each generation (from each run's history)."
      : "Best so far against evaluations done, in the order the optimiser asked for them; failed evaluations count as spent budget."));
  }

  const rows = loaded.map((l, i) => h("tr", { dataset: { runId: l.run.id, best: l.best ?? "", spent: String(l.spent) } },
    h("td", { "data-label": "Run" }, h("span", { class: "swatch-dot", dataset: { color: PALETTE[i % PALETTE.length] } }, "●"), " ",
      h("a", { href: `#/runs/${enc(l.run.id)}`, class: "run-name" }, l.run.name || l.run.id)),
    h("td", { "data-label": "Status" }, statusBadge(l.run.status)),
    h("td", { "data-label": "Algorithm" }, fmt.algorithm(l.run)),
    h("td", { "data-label": "Problem" }, `${fmt.robot(l.run.problem)} · ${fmt.controller(l.run.problem)}`),
    h("td", { "data-label": "Evaluations", class: "num" }, fmt.int(l.spent), l.cut ? h("span", { class: "muted" }, ` (first ${fmt.int(MAX_EVALS)})`) : null),
    h("td", { "data-label": "Best so far", class: "num" }, fmt.fitness(l.best)),
    h("td", { "data-label": "Held-out", class: "num", dataset: { heldOut: l.held?.score ?? "" },
      title: l.held ? `the best vector on ${l.held.trials} held-out trials` : "not validated: modgait validate RUN_ID" },
    l.held ? fmt.fitness(l.held.score) : "–")));
  replace(tableCard.body, h("div", { class: "table-wrap" }, h("table", { class: "table compare-table" },
    h("thead", {}, h("tr", {}, ["Run", "Status", "Algorithm", "Problem", "Evaluations", "Best so far", "Held-out"].map((t) =>
      h("th", { class: ["Evaluations", "Best so far", "Held-out"].includes(t) ? "num" : null }, t)))),
    h("tbody", {}, rows))));
  for (const dot of tableCard.querySelectorAll(".swatch-dot")) dot.style.color = dot.dataset.color;
  await listing;
}
