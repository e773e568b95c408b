// A co-evolution's umbrella run: the archive as a descriptor x descriptor grid coloured by
// fitness (each filled cell's body drawn from above), the best bodies with their gaits and
// the outer loop's learning curve. Everything comes from the umbrella's artifact
// coevolution-archive.json (taskmanager.coevolution.elites.archive_view) and, for the
// gaits, the body runs' best.gif.

import { api, enc } from "../api.js";
import { lineChart, mount, PALETTE } from "../charts.js";
import { empty, h, s } from "../dom.js";
import * as fmt from "../format.js";

export const VIEW_ARTIFACT = "coevolution-archive.json";
const BEST_BODIES = 3;
const MODULE_COLOURS = { core: "#1b2430", block: "#0072b2", hinge: "#e69f00", vertebra: "#cc79a7" };
// viridis at five stops: ordered in lightness, readable with colour-vision deficiencies
const RAMP = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];

export function rampColour(t) {
  const u = Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0)) * (RAMP.length - 1);
  const i = Math.min(RAMP.length - 2, Math.floor(u));
  const f = u - i;
  const c = RAMP[i].map((v, k) => Math.round(v + (RAMP[i + 1][k] - v) * f));
  return `rgb(${c[0]},${c[1]},${c[2]})`;
}

const label = (name) => name.replaceAll("_", " ");

// The body seen from above, fitted into a size x size box at (x0, y0): a square per module
// (coloured by type, the core dark), a line from each to the module it hangs from.
export function bodySketch(modules, x0, y0, size, { stroke = "#ffffff" } = {}) {
  const xs = modules.map((m) => m[0]);
  const ys = modules.map((m) => m[1]);
  const span = Math.max(Math.max(...xs) - Math.min(...xs), Math.max(...ys) - Math.min(...ys)) + 1;
  const unit = size / span;
  const cx = x0 + size / 2 - ((Math.max(...xs) + Math.min(...xs)) / 2) * unit;
  const cy = y0 + size / 2 + ((Math.max(...ys) + Math.min(...ys)) / 2) * unit;
  const at = (m) => [cx + m[0] * unit, cy - m[1] * unit]; // y up, as the ground tracks
  const g = s("g", { class: "body-sketch" });
  for (const m of modules) {
    if (m[4] < 0) continue;
    const [ax, ay] = at(m);
    const [bx, by] = at(modules[m[4]]);
    g.append(s("line", { x1: ax.toFixed(1), y1: ay.toFixed(1), x2: bx.toFixed(1), y2: by.toFixed(1), stroke, "stroke-width": Math.max(1, unit * 0.18) }));
  }
  const side = unit * 0.72;
  for (const m of modules) {
    const [ax, ay] = at(m);
    g.append(s("rect", { x: (ax - side / 2).toFixed(1), y: (ay - side / 2).toFixed(1), width: side.toFixed(1), height: side.toFixed(1),
      fill: MODULE_COLOURS[m[3]] || "#888888", stroke, "stroke-width": 0.8, "data-type": m[3] }));
  }
  return g;
}

function elitesTitle(e) {
  const held = e.held_out && Number.isFinite(e.held_out.score) ? `, held-out ${fmt.fitness(e.held_out.score)}` : "";
  return `#${e.rank} · cell (${e.cell.join(", ")}) · fitness ${fmt.fitness(e.fitness)}${held} · ${e.modules.length} modules`;
}

// The archive grid for `width` pixels: x = the first descriptor, y = the second (up).
function archiveSvg(width, view) {
  const [nx, ny] = view.grid.bins;
  const [dx, dy] = view.grid.descriptors;
  const [rx, ry] = view.grid.ranges;
  const m = { top: 10, right: 12, bottom: 46, left: 52 };
  const cell = Math.max(12, Math.min(64, Math.floor((width - m.left - m.right) / nx)));
  const w = cell * nx;
  const ht = cell * ny;
  const fits = view.elites.map((e) => e.fitness);
  const lo = Math.min(...fits);
  const hi = Math.max(...fits);
  const t = (f) => (hi > lo ? (f - lo) / (hi - lo) : 1);
  const g = s("g", { transform: `translate(${m.left},${m.top})` });
  for (let i = 0; i < nx; i += 1) {
    for (let j = 0; j < ny; j += 1) {
      g.append(s("rect", { class: "archive-empty", x: i * cell, y: ht - (j + 1) * cell, width: cell, height: cell }));
    }
  }
  for (const e of view.elites) {
    const [i, j] = e.cell;
    const x = i * cell;
    const y = ht - (j + 1) * cell;
    const link = s("a", { href: e.run_id ? `#/runs/${enc(e.run_id)}` : null, class: "archive-cell",
      dataset: { cell: e.cell.join(","), rank: String(e.rank), fitness: String(e.fitness), runId: e.run_id || "" } },
    s("title", {}, elitesTitle(e)),
    s("rect", { x, y, width: cell, height: cell, fill: rampColour(t(e.fitness)), stroke: "#ffffff", "stroke-width": 1 }));
    if (cell >= 18) link.append(bodySketch(e.modules, x + cell * 0.1, y + cell * 0.1, cell * 0.8));
    g.append(link);
  }
  const ax = s("g", { class: "axis" },
    s("line", { x1: 0, x2: w, y1: ht, y2: ht }), s("line", { x1: 0, x2: 0, y1: 0, y2: ht }),
    s("text", { x: 0, y: ht + 16, "text-anchor": "start" }, String(rx[0])),
    s("text", { x: w, y: ht + 16, "text-anchor": "end" }, String(rx[1])),
    s("text", { x: -6, y: ht, "text-anchor": "end" }, String(ry[0])),
    s("text", { x: -6, y: 10, "text-anchor": "end" }, String(ry[1])),
    s("text", { class: "label", x: w / 2, y: ht + 34, "text-anchor": "middle" }, label(dx)),
    s("text", { class: "label", transform: `translate(${-38},${ht / 2}) rotate(-90)`, "text-anchor": "middle" }, label(dy)));
  g.append(ax);
  const total = width > w + m.left + m.right ? w + m.left + m.right : width;
  return s("svg", { class: "chart-svg archive-svg", width: total, height: ht + m.top + m.bottom,
    viewBox: `0 0 ${total} ${ht + m.top + m.bottom}`, role: "img",
    "aria-label": `archive of ${view.elites.length} bodies: ${label(dx)} by ${label(dy)}, coloured by fitness` }, g);
}

function fitnessLegend(view) {
  const fits = view.elites.map((e) => e.fitness);
  const lo = Math.min(...fits);
  const hi = Math.max(...fits);
  const steps = 24;
  const bar = s("svg", { class: "ramp", width: 160, height: 12, viewBox: "0 0 160 12", "aria-hidden": "true" },
    Array.from({ length: steps }, (_, k) => s("rect", { x: (k * 160) / steps, y: 0, width: 160 / steps + 0.5, height: 12,
      fill: rampColour(k / (steps - 1)) })));
  const types = Object.entries(MODULE_COLOURS).map(([type, colour]) => h("span", { class: "legend-item" },
    s("svg", { width: 10, height: 10, viewBox: "0 0 10 10", "aria-hidden": "true" }, s("rect", { x: 0, y: 0, width: 10, height: 10, fill: colour })),
    type));
  return h("div", { class: "legend archive-legend" },
    h("span", { class: "legend-item", dataset: { low: String(lo), high: String(hi) } },
      `fitness ${fmt.fitness(lo)} `, bar, ` ${fmt.fitness(hi)}`),
    types);
}

// The archive card's body: grid, legend and what it shows.
export function archive(target, view) {
  if (!view.elites.length) {
    target.replaceChildren(empty("No body has been scored yet: the archive fills as the outer loop's generations are told."));
    return null;
  }
  const host = h("div", { class: "chart-host" });
  const [nx, ny] = view.grid.bins;
  const filled = new Set(view.elites.map((e) => e.cell.join(","))).size;
  const note = view.grid.own
    ? `${filled} of ${nx * ny} cells hold an elite (one body per cell, the fittest).`
    : `The body GA has no grid: its ${view.elites.length} bodies are placed on MAP-Elites' default grid (${filled} cells).`;
  target.replaceChildren(fitnessLegend(view), host, h("p", { class: "muted" }, note,
    " Each cell's body is drawn from above (forward = right); click a cell for its body run."));
  return mount(host, (w) => archiveSvg(w, view));
}

// The best bodies: a larger sketch, the training and held-out scores, and the body run's
// best.gif when one was rendered (`modgait coevolve --render-top K`, or `modgait render`).
export function bestBodies(target, view, { signal, gifUrls, serverArgs }) {
  const top = view.elites.slice(0, BEST_BODIES);
  if (!top.length) {
    target.replaceChildren(empty("The best bodies appear when the first generation of bodies is told."));
    return;
  }
  const items = top.map((e) => {
    const gif = h("div", { class: "gait-slot" });
    const held = e.held_out && Number.isFinite(e.held_out.score)
      ? `held-out ${fmt.fitness(e.held_out.score)} (${e.held_out.trials} trials)` : "no held-out score";
    const item = h("li", { class: "best-body", dataset: { rank: String(e.rank), runId: e.run_id || "" } },
      s("svg", { class: "body-large", width: 120, height: 120, viewBox: "0 0 120 120", role: "img",
        "aria-label": `body ${e.rank} seen from above` }, s("rect", { x: 0, y: 0, width: 120, height: 120, fill: "#f4f6f8" }),
      bodySketch(e.modules, 8, 8, 104)),
      h("div", {}, h("strong", {}, `#${e.rank} · fitness ${fmt.fitness(e.fitness)}`), h("br"),
        h("span", { class: "held-out" }, held), h("br"),
        `${e.modules.length} modules · cell (${e.cell.join(", ")})`, h("br"),
        e.run_id ? h("a", { href: `#/runs/${enc(e.run_id)}` }, `body run ${e.run_id}`) : "body run unknown"),
      gif);
    if (e.run_id) loadGif(e, gif, { signal, gifUrls, serverArgs });
    return item;
  });
  target.replaceChildren(h("ul", { class: "best-bodies" }, items));
}

async function loadGif(e, slot, { signal, gifUrls, serverArgs }) {
  const path = `/runs/${enc(e.run_id)}/artifacts`;
  try {
    const list = (await api(path, { signal })).artifacts || [];
    if (!list.some((a) => a.name === "best.gif")) {
      slot.replaceChildren(h("p", { class: "muted" }, "No gait rendered yet:"), h("code", {}, `modgait render ${e.run_id} ${serverArgs} --upload`));
      return;
    }
    const blob = await api(`${path}/best.gif`, { signal, blob: true, accept: "image/gif" });
    const url = URL.createObjectURL(blob);
    gifUrls.push(url);
    slot.replaceChildren(h("img", { class: "gait gait-small", src: url, alt: `learned gait of body ${e.rank}` }));
  } catch (err) {
    if (err.name === "AbortError") return;
    slot.replaceChildren(h("p", { class: "muted" }, `gait not loaded: ${err.message}`));
  }
}

// The outer loop's learning curve: best of each generation of bodies and best so far, and
// the archive's QD-score (coverage in the tooltip).
export function outerCurve(target, curve, unit = null) {
  const byGen = new Map(curve.map((c) => [c.generation, c]));
  const pts = (key) => curve.map((c) => ({ x: c.generation, y: c[key] }));
  const tooltip = (x) => {
    const c = byGen.get(x);
    if (!c) return [];
    return [h("strong", {}, `generation of bodies ${c.generation}`), h("br"),
      `best ${fmt.fitness(c.best)} · best so far ${fmt.fitness(c.best_so_far)}`, h("br"),
      `${c.cells} cells, coverage ${(100 * c.coverage).toFixed(0)} %`, h("br"), `QD-score ${fmt.fitness(c.qd_score)}`];
  };
  const fitness = h("div", { class: "chart-host" });
  const qd = h("div", { class: "chart-host" });
  target.replaceChildren(fitness, qd, h("p", { class: "muted" },
    "QD-score: the sum of each filled cell's best fitness, clipped at 0. Coverage: the share of the grid's cells holding a body."));
  const a = mount(fitness, (w) => lineChart(w, { series: [
    { key: "best", label: "best of generation", color: PALETTE[0], points: pts("best"), dots: true },
    { key: "best_so_far", label: "best so far", color: PALETTE[2], points: pts("best_so_far"), step: true, dash: "6 3" },
  ], xLabel: "generation of bodies", yLabel: fmt.withUnit("fitness", unit), tooltip, height: w < 500 ? 220 : 260 }));
  const b = mount(qd, (w) => lineChart(w, { series: [
    { key: "qd_score", label: "QD-score", color: PALETTE[1], points: pts("qd_score"), dots: true },
  ], xLabel: "generation of bodies", yLabel: "QD-score", tooltip, height: w < 500 ? 180 : 200 }));
  return () => { a(); b(); };
}
