// The run page's analysis charts, inline SVG like charts.js: parameter importance (a bar per
// named parameter), slice plots (the score against each parameter, one small plot each,
// coloured by evaluation index) and parallel coordinates (one line per evaluation across the
// parameters and the score, the best drawn on top).
//
// Parameters are drawn as the optimiser sees them, in [-1, 1]; "→ Hz" names the unit of the
// physical value the controller maps a coordinate to (Run.parameters), which the server
// cannot compute without the robot.

import { h, s } from "./dom.js";
import { PALETTE, ticks } from "./charts.js";
import * as fmt from "./format.js";

const BEST = PALETTE[1]; // vermillion: the best evaluation in every chart
// viridis from its dark end to yellow: early evaluations dark, late ones light
const RAMP = ["#440154", "#3b528b", "#21918c", "#5ec962", "#fde725"];

export function rampColour(t) {
  const x = Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0)) * (RAMP.length - 1);
  const i = Math.min(RAMP.length - 2, Math.floor(x));
  const f = x - i;
  const a = RAMP[i].match(/\w\w/g).map((c) => parseInt(c, 16));
  const b = RAMP[i + 1].match(/\w\w/g).map((c) => parseInt(c, 16));
  return `rgb(${a.map((v, k) => Math.round(v + (b[k] - v) * f)).join(",")})`;
}

// "frequency → Hz": the coordinate's name and the unit of what it maps to
export function axisName(p) {
  return p.unit ? `${p.name} → ${p.unit}` : p.name;
}

function span(values) {
  let lo = Infinity;
  let hi = -Infinity;
  for (const v of values) {
    if (!Number.isFinite(v)) continue;
    lo = Math.min(lo, v);
    hi = Math.max(hi, v);
  }
  if (lo === Infinity) return [0, 1];
  if (lo === hi) return [lo - 0.5, hi + 0.5];
  const pad = (hi - lo) * 0.05;
  return [lo - pad, hi + pad];
}

function svg(width, height, label, ...children) {
  return s("svg", { class: "chart-svg", width, height, viewBox: `0 0 ${width} ${height}`, role: "img", "aria-label": label },
    ...children);
}

function legendRamp(n) {
  const stops = RAMP.map((c, i) => s("stop", { offset: `${(100 * i) / (RAMP.length - 1)}%`, "stop-color": c }));
  return h("div", { class: "legend ramp-legend" },
    h("span", { class: "muted" }, "evaluation index: first"),
    svg(120, 12, "colour scale from the first to the last evaluation",
      s("defs", {}, s("linearGradient", { id: "ramp-gradient" }, stops)),
      s("rect", { x: 0, y: 1, width: 120, height: 10, fill: "url(#ramp-gradient)" })),
    h("span", { class: "muted" }, `last (${fmt.int(n)})`),
    h("span", { class: "legend-item" }, svg(18, 10, "best", s("circle", { cx: 9, cy: 5, r: 4, fill: "none", stroke: BEST, "stroke-width": 2 })),
      "best"));
}

// parameters: [{name, unit, importance}] most important first
export function importanceBars(width, parameters) {
  const rowH = 22;
  const longest = Math.max(...parameters.map((p) => axisName(p).length), 4);
  const labelW = Math.min(Math.max(90, longest * 7), Math.floor(width * 0.45));
  const barW = Math.max(60, width - labelW - 70);
  const height = parameters.length * rowH + 8;
  const g = s("g", { transform: "translate(0,4)" });
  parameters.forEach((p, i) => {
    const y = i * rowH;
    const name = axisName(p);
    const fits = Math.floor(labelW / 7);
    g.append(s("g", { class: "importance-bar", "data-name": p.name, "data-importance": p.importance },
      s("text", { x: labelW - 6, y: y + 15, "text-anchor": "end" }, name.length > fits ? `…${name.slice(-(fits - 1))}` : name,
        s("title", {}, name)),
      s("rect", { x: labelW, y: y + 3, width: Math.max(1, p.importance * barW), height: rowH - 6, fill: i === 0 ? BEST : PALETTE[0] },
        s("title", {}, `${name}: ${(100 * p.importance).toFixed(1)} % of the score's variance`)),
      s("text", { x: labelW + p.importance * barW + 6, y: y + 15, class: "value" }, `${(100 * p.importance).toFixed(1)} %`)));
  });
  return h("figure", { class: "chart" }, h("div", { class: "chart-plot" }, svg(width, height, "parameter importance", g)));
}

// points: [{index, params, fitness}] of done evaluations; best: the best one's index
export function slices(width, parameters, points, { unit = null, best = null } = {}) {
  const cols = Math.max(1, Math.min(4, Math.floor(width / 230)));
  const cellW = Math.floor(width / cols);
  const cellH = 170;
  const m = { top: 8, right: 10, bottom: 34, left: 48 };
  const w = cellW - m.left - m.right;
  const ht = cellH - m.top - m.bottom;
  const [y0, y1] = span(points.map((p) => p.fitness));
  const y = (v) => ht - ((v - y0) / (y1 - y0)) * ht;
  const x = (v) => ((v + 1) / 2) * w;
  const yt = ticks(y0, y1, 3);
  yt.values = yt.values.filter((v) => v >= y0 && v <= y1);
  const last = Math.max(1, ...points.map((p) => p.index));
  const grid = h("div", { class: "slices" });
  parameters.forEach((param, k) => {
    const g = s("g", { transform: `translate(${m.left},${m.top})` });
    const ax = s("g", { class: "axis" }, s("line", { x1: 0, x2: w, y1: ht, y2: ht }), s("line", { x1: 0, x2: 0, y1: 0, y2: ht }));
    for (const v of [-1, 0, 1]) ax.append(s("text", { x: x(v), y: ht + 14, "text-anchor": "middle" }, String(v)));
    for (const v of yt.values) ax.append(s("text", { x: -5, y: y(v) + 4, "text-anchor": "end" }, fmt.fitness(v)));
    ax.append(s("text", { class: "slice-label", x: w / 2, y: ht + 29, "text-anchor": "middle" }, axisName(param)));
    const dots = s("g", { class: "dots" });
    let top = null;
    for (const p of points) {
      const c = s("circle", { cx: x(p.params[k]).toFixed(1), cy: y(p.fitness).toFixed(1), r: 2.2, fill: rampColour(p.index / last), "fill-opacity": 0.8 });
      if (p.index === best) top = p;
      dots.append(c);
    }
    if (top) dots.append(s("circle", { class: "best", cx: x(top.params[k]), cy: y(top.fitness), r: 5, fill: "none", stroke: BEST, "stroke-width": 2 }));
    g.append(ax, dots);
    grid.append(h("div", { class: "slice", dataset: { name: param.name } },
      svg(cellW, cellH, `${fmt.withUnit("fitness", unit)} against ${param.name}`, g)));
  });
  return h("figure", { class: "chart" }, legendRamp(last + 1), grid,
    h("figcaption", { class: "muted" }, `y: ${fmt.withUnit("fitness", unit)}; x: each parameter in [-1, 1] as the optimiser sets it (→ the unit of the value it maps to).`));
}

export function parallel(width, parameters, points, { unit = null, best = null } = {}) {
  const axes = [...parameters.map((p, k) => ({ label: axisName(p), name: p.name, get: (e) => e.params[k], lo: -1, hi: 1 })),
    { label: fmt.withUnit("fitness", unit), name: "fitness", get: (e) => e.fitness, ...(() => { const [lo, hi] = span(points.map((e) => e.fitness)); return { lo, hi }; })() }];
  const m = { top: 18, right: 40, bottom: 120, left: 40 };
  const plotW = Math.max(width, axes.length * 46 + m.left + m.right);
  const w = plotW - m.left - m.right;
  const ht = 260;
  const height = ht + m.top + m.bottom;
  const ax = (i) => (axes.length === 1 ? w / 2 : (i / (axes.length - 1)) * w);
  const yv = (a, v) => ht - ((v - a.lo) / (a.hi - a.lo)) * ht;
  const g = s("g", { transform: `translate(${m.left},${m.top})` });
  const lines = s("g", { class: "lines" });
  const last = Math.max(1, ...points.map((p) => p.index));
  let top = null;
  const path = (e) => axes.map((a, i) => `${i ? "L" : "M"}${ax(i).toFixed(1)},${yv(a, a.get(e)).toFixed(1)}`).join("");
  for (const e of points) {
    if (e.index === best) top = e;
    lines.append(s("path", { d: path(e), fill: "none", stroke: rampColour(e.index / last), "stroke-opacity": 0.35, "stroke-width": 1 }));
  }
  if (top) {
    lines.append(s("path", { class: "best", d: path(top), fill: "none", stroke: BEST, "stroke-width": 3 },
      s("title", {}, `best evaluation #${top.index}: ${fmt.fitness(top.fitness)}`)));
  }
  const axesG = s("g", { class: "axis" });
  axes.forEach((a, i) => {
    const x = ax(i);
    axesG.append(s("line", { x1: x, x2: x, y1: 0, y2: ht }),
      s("text", { x, y: -5, "text-anchor": "middle" }, a.name === "fitness" ? fmt.fitness(a.hi) : "1"),
      s("text", { x, y: ht + 13, "text-anchor": "middle" }, a.name === "fitness" ? fmt.fitness(a.lo) : "-1"),
      s("text", { class: "pc-label", transform: `translate(${x + 4},${ht + 22}) rotate(45)`, "text-anchor": "start" },
        a.label.length > 22 ? `…${a.label.slice(-21)}` : a.label, s("title", {}, a.label)));
  });
  g.append(lines, axesG);
  return h("figure", { class: "chart" }, legendRamp(last + 1),
    h("div", { class: "chart-plot parallel-plot" }, svg(plotW, height, "parallel coordinates of the evaluations", g)),
    h("figcaption", { class: "muted" }, `One line per evaluation: each parameter in [-1, 1] (→ the unit of the value it maps to), then ${fmt.withUnit("fitness", unit)}; the best is drawn thick.`));
}
