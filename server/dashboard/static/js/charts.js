// Inline SVG charts drawn by hand: a line chart (learning curve), a histogram (fitness
// distribution) and a floor-plane plot (ground tracks). Each is drawn for the width of
// its container and redrawn when that width changes, so text stays readable on phones.

import { h, s } from "./dom.js";

// Okabe-Ito: distinguishable with the common colour-vision deficiencies.
export const PALETTE = ["#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9", "#7a5a00", "#000000"];

const M = { top: 14, right: 16, bottom: 42, left: 62 };

export function niceStep(span, target) {
  if (!(span > 0)) return 1;
  const raw = span / Math.max(1, target);
  const mag = 10 ** Math.floor(Math.log10(raw));
  const f = raw / mag;
  return (f <= 1 ? 1 : f <= 2 ? 2 : f <= 2.5 ? 2.5 : f <= 5 ? 5 : 10) * mag;
}

export function ticks(lo, hi, target, fixedStep) {
  const step = fixedStep || niceStep(hi - lo, target);
  const out = [];
  const first = Math.ceil(lo / step - 1e-9) * step;
  for (let v = first; v <= hi + step * 1e-9 && out.length < 100; v += step) out.push(Number(v.toPrecision(12)));
  return { step, values: out };
}

function tickLabel(v, step) {
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e6 || a < 1e-4)) return v.toExponential(1);
  // as many decimals as the step needs (0.25 -> 2), so neighbouring labels differ
  let decimals = 0;
  while (decimals < 6 && Math.abs(Math.round(step * 10 ** decimals) - step * 10 ** decimals) > 1e-6 * 10 ** decimals) decimals += 1;
  return v.toFixed(decimals);
}

function extent(values, pad = 0.05) {
  let lo = Infinity;
  let hi = -Infinity;
  for (const v of values) {
    if (!Number.isFinite(v)) continue;
    if (v < lo) lo = v;
    if (v > hi) hi = v;
  }
  if (lo === Infinity) return [0, 1];
  if (lo === hi) {
    const d = Math.abs(lo) > 0 ? Math.abs(lo) * 0.1 : 1;
    return [lo - d, hi + d];
  }
  const p = (hi - lo) * pad;
  return [lo - p, hi + p];
}

function axes(g, { x, y, xt, yt, w, ht, xLabel, yLabel }) {
  const grid = s("g", { class: "grid" });
  for (const v of yt.values) grid.append(s("line", { x1: 0, x2: w, y1: y(v), y2: y(v) }));
  for (const v of xt.values) grid.append(s("line", { x1: x(v), x2: x(v), y1: 0, y2: ht }));
  const ax = s("g", { class: "axis" },
    s("line", { x1: 0, x2: w, y1: ht, y2: ht }),
    s("line", { x1: 0, x2: 0, y1: 0, y2: ht }));
  for (const v of xt.values) {
    ax.append(s("text", { x: x(v), y: ht + 16, "text-anchor": "middle" }, tickLabel(v, xt.step)));
  }
  for (const v of yt.values) {
    ax.append(s("text", { x: -6, y: y(v) + 4, "text-anchor": "end" }, tickLabel(v, yt.step)));
  }
  if (xLabel) ax.append(s("text", { class: "label", x: w / 2, y: ht + 34, "text-anchor": "middle" }, xLabel));
  if (yLabel) {
    ax.append(s("text", { class: "label", transform: `translate(${-48},${ht / 2}) rotate(-90)`, "text-anchor": "middle" }, yLabel));
  }
  g.append(grid, ax);
}

function legend(items) {
  return h("div", { class: "legend" }, items.map((it) =>
    h("span", { class: "legend-item" },
      h("span", { class: ["swatch", it.dash ? "dashed" : null], dataset: { color: it.color } }, svgSwatch(it)),
      it.label)));
}

function svgSwatch(it) {
  return s("svg", { width: 18, height: 10, viewBox: "0 0 18 10", "aria-hidden": "true" },
    s("line", { x1: 1, x2: 17, y1: 5, y2: 5, stroke: it.color, "stroke-width": 2.5, "stroke-dasharray": it.dash || null }));
}

function pathData(points, x, y, step) {
  let d = "";
  let prev = null;
  for (const p of points) {
    if (!Number.isFinite(p.y)) continue;
    if (prev === null) d += `M${x(p.x).toFixed(1)},${y(p.y).toFixed(1)}`;
    else if (step) d += `H${x(p.x).toFixed(1)}V${y(p.y).toFixed(1)}`;
    else d += `L${x(p.x).toFixed(1)},${y(p.y).toFixed(1)}`;
    prev = p;
  }
  return d;
}

// series: [{key, label, color, points: [{x, y}], step?, dots?, dash?}]
export function lineChart(width, { series, xLabel, yLabel, height = 300, tooltip }) {
  const w = Math.max(120, width - M.left - M.right);
  const ht = height - M.top - M.bottom;
  const xs = series.flatMap((sr) => sr.points.map((p) => p.x));
  const ys = series.flatMap((sr) => sr.points.map((p) => p.y));
  let [x0, x1] = extent(xs, 0);
  if (x0 === x1) x1 = x0 + 1;
  const [y0, y1] = extent(ys);
  const x = (v) => ((v - x0) / (x1 - x0)) * w;
  const y = (v) => ht - ((v - y0) / (y1 - y0)) * ht;
  const xt = ticks(x0, x1, Math.max(2, Math.floor(w / 70)));
  if (xt.step < 1) Object.assign(xt, ticks(x0, x1, Math.max(1, Math.round(x1 - x0))));
  xt.values = xt.values.filter((v) => Number.isInteger(v));
  const yt = ticks(y0, y1, Math.max(3, Math.floor(ht / 45)));
  yt.values = yt.values.filter((v) => v >= y0 && v <= y1);

  const g = s("g", { transform: `translate(${M.left},${M.top})` });
  axes(g, { x, y, xt, yt, w, ht, xLabel, yLabel });
  const n = Math.max(...series.map((sr) => sr.points.length), 1);
  const r = n > 300 ? 1.4 : n > 60 ? 2 : 3;
  for (const sr of series) {
    const sg = s("g", { class: "series", "data-series": sr.key });
    sg.append(s("path", { d: pathData(sr.points, x, y, sr.step), fill: "none", stroke: sr.color,
      "stroke-width": sr.width || 2, "stroke-dasharray": sr.dash || null, "stroke-linejoin": "round" }));
    if (sr.dots) {
      for (const p of sr.points) {
        if (Number.isFinite(p.y)) sg.append(s("circle", { cx: x(p.x).toFixed(1), cy: y(p.y).toFixed(1), r, fill: sr.color }));
      }
    }
    g.append(sg);
  }
  const svg = s("svg", { class: "chart-svg", width, height, viewBox: `0 0 ${width} ${height}`, role: "img",
    "aria-label": `${yLabel} per ${xLabel}` }, g);
  const fig = h("figure", { class: "chart" }, legend(series), h("div", { class: "chart-plot" }, svg));
  if (tooltip) addHover(fig, svg, g, { x, y, x0, x1, w, ht, series, tooltip });
  return fig;
}

// Crosshair + tooltip at the nearest x (generation) under the pointer.
function addHover(fig, svg, g, { x, x0, x1, w, ht, series, tooltip }) {
  const guide = s("line", { class: "guide", x1: 0, x2: 0, y1: 0, y2: ht, visibility: "hidden" });
  const overlay = s("rect", { class: "overlay", x: 0, y: 0, width: w, height: ht, fill: "transparent" });
  g.append(guide, overlay);
  const tip = h("div", { class: "tooltip", hidden: true });
  fig.querySelector(".chart-plot").append(tip);
  const xsAll = [...new Set(series.flatMap((sr) => sr.points.map((p) => p.x)))].sort((a, b) => a - b);
  const move = (ev) => {
    const box = svg.getBoundingClientRect();
    const px = ((ev.clientX - box.left) * (svg.viewBox.baseVal.width / box.width)) - M.left;
    const xv = x0 + (px / w) * (x1 - x0);
    let best = xsAll[0];
    for (const v of xsAll) if (Math.abs(v - xv) < Math.abs(best - xv)) best = v;
    if (best === undefined) return;
    guide.setAttribute("x1", x(best));
    guide.setAttribute("x2", x(best));
    guide.setAttribute("visibility", "visible");
    tip.replaceChildren(...tooltip(best));
    tip.hidden = false;
    const left = Math.min(box.width - 170, Math.max(0, (x(best) + M.left) * (box.width / svg.viewBox.baseVal.width) + 12));
    tip.dataset.left = String(Math.round(left));
    tip.style.left = `${left}px`;
  };
  const leave = () => {
    guide.setAttribute("visibility", "hidden");
    tip.hidden = true;
  };
  overlay.addEventListener("pointermove", move);
  overlay.addEventListener("pointerleave", leave);
}

export function histogram(width, values, { xLabel = "fitness", height = 240, color = PALETTE[0] } = {}) {
  const w = Math.max(120, width - M.left - M.right);
  const ht = height - M.top - M.bottom;
  const finite = values.filter(Number.isFinite);
  let [lo, hi] = extent(finite, 0);
  // at least 10 bins: with a handful of values (one evaluation per generation) the square-root
  // rule gives one bin, a single full-width bar that shows nothing of where the values lie
  const nb = Math.max(10, Math.min(30, Math.ceil(Math.sqrt(finite.length))));
  if (lo === hi) { lo -= 0.5; hi += 0.5; }
  const bw = (hi - lo) / nb;
  const counts = new Array(nb).fill(0);
  for (const v of finite) counts[Math.min(nb - 1, Math.floor((v - lo) / bw))] += 1;
  const cmax = Math.max(1, ...counts);
  const x = (v) => ((v - lo) / (hi - lo)) * w;
  const y = (c) => ht - (c / cmax) * ht;
  const xt = ticks(lo, hi, Math.max(2, Math.floor(w / 80)));
  xt.values = xt.values.filter((v) => v >= lo && v <= hi);
  const yt = ticks(0, cmax, Math.min(cmax, 5));
  yt.values = yt.values.filter((v) => Number.isInteger(v));
  const g = s("g", { transform: `translate(${M.left},${M.top})` });
  axes(g, { x, y, xt, yt, w, ht, xLabel, yLabel: "evaluations" });
  const bars = s("g", { class: "bars" });
  counts.forEach((c, i) => {
    if (c === 0) return;
    const a = lo + i * bw;
    bars.append(s("rect", { x: x(a) + 0.5, y: y(c), width: Math.max(1, x(a + bw) - x(a) - 1), height: ht - y(c), fill: color },
      s("title", {}, `${tickLabel(a, bw / 10)} to ${tickLabel(a + bw, bw / 10)}: ${c} evaluation${c === 1 ? "" : "s"}`)));
  });
  g.append(bars);
  return h("figure", { class: "chart" }, h("div", { class: "chart-plot" },
    s("svg", { class: "chart-svg", width, height, viewBox: `0 0 ${width} ${height}`, role: "img",
      "aria-label": `histogram of ${finite.length} fitness values` }, g)));
}

// The 2-D non-dominated points of `pts` ({x, y}, both maximised), by x: the staircase of the
// chosen pair of objectives (with three objectives the full front has more members).
export function front2d(pts) {
  const sorted = [...pts].sort((a, b) => b.x - a.x || b.y - a.y);
  const out = [];
  let bestY = -Infinity;
  for (const p of sorted) {
    if (p.y > bestY) { out.push(p); bestY = p.y; }
  }
  return out.reverse();
}

// points: [{x, y, front, label}]; the front members coloured, the rest grey, and the 2-D
// front of the chosen axes drawn as a staircase (every objective is maximised).
export function scatter(width, points, { xLabel, yLabel, height = 320 } = {}) {
  const w = Math.max(120, width - M.left - M.right);
  const ht = height - M.top - M.bottom;
  const ok = points.filter((p) => Number.isFinite(p.x) && Number.isFinite(p.y));
  const [x0, x1] = extent(ok.map((p) => p.x));
  const [y0, y1] = extent(ok.map((p) => p.y));
  const x = (v) => ((v - x0) / (x1 - x0)) * w;
  const y = (v) => ht - ((v - y0) / (y1 - y0)) * ht;
  const xt = ticks(x0, x1, Math.max(2, Math.floor(w / 80)));
  xt.values = xt.values.filter((v) => v >= x0 && v <= x1);
  const yt = ticks(y0, y1, Math.max(3, Math.floor(ht / 45)));
  yt.values = yt.values.filter((v) => v >= y0 && v <= y1);
  const g = s("g", { transform: `translate(${M.left},${M.top})` });
  axes(g, { x, y, xt, yt, w, ht, xLabel, yLabel });
  const stairs = front2d(ok);
  let d = "";
  // from each front point down to the next one's value, then across to it: the staircase that
  // bounds what the front dominates (beyond a point's x only the points further right count)
  stairs.forEach((p, i) => { d += i ? `V${y(p.y).toFixed(1)}H${x(p.x).toFixed(1)}` : `M${x(p.x).toFixed(1)},${y(p.y).toFixed(1)}`; });
  g.append(s("path", { class: "front-line", d, fill: "none", stroke: PALETTE[1], "stroke-width": 2 }));
  const r = ok.length > 300 ? 2 : 3.5;
  const dots = s("g", { class: "dots front-dots" });
  for (const p of [...ok.filter((q) => !q.front), ...ok.filter((q) => q.front)]) {
    dots.append(s("circle", { class: p.front ? "front" : "dominated", cx: x(p.x).toFixed(1), cy: y(p.y).toFixed(1), r,
      fill: p.front ? PALETTE[0] : "#b8c0c8" }, s("title", {}, p.label)));
  }
  g.append(dots);
  const items = [{ label: "on the Pareto front", color: PALETTE[0] }, { label: "dominated", color: "#b8c0c8" },
    { label: "front of these two axes", color: PALETTE[1] }];
  return h("figure", { class: "chart" }, legend(items), h("div", { class: "chart-plot" },
    s("svg", { class: "chart-svg", width, height, viewBox: `0 0 ${width} ${height}`, role: "img",
      "aria-label": `${yLabel} against ${xLabel}: ${ok.length} evaluations` }, g)));
}

// traces: [{label, color, paths: [[[t, forward, left], ...], ...]}] in each trial's start frame
// (see parts.startFrame), drawn with equal scale on both axes.
export const TRACKS_FRAME = "Seen from above in each trial's start frame (forward = right, left = up)";
const TRACKS_CAPTION = `${TRACKS_FRAME}; hollow dot = start, filled dot = end; solid, dashed, dotted = trials 0, 1, 2; + = origin.`;

export function tracks(width, traces, { maxHeight = 460, caption = TRACKS_CAPTION } = {}) {
  const pts = traces.flatMap((tr) => tr.paths.flat()).filter((p) => Array.isArray(p) && p.length >= 3);
  const xs = [0, ...pts.map((p) => p[1])];
  const ys = [0, ...pts.map((p) => p[2])];
  let [xa, xb] = extent(xs, 0.08);
  let [ya, yb] = extent(ys, 0.08);
  // at least 0.5 m each way so a robot that barely moved is not blown up to fill the plot
  const grow = (a, b) => { const c = (a + b) / 2; const d = Math.max(b - a, 0.5) / 2; return [c - d, c + d]; };
  [xa, xb] = grow(xa, xb);
  [ya, yb] = grow(ya, yb);
  const w = Math.max(120, width - M.left - M.right);
  const ht = Math.min(maxHeight - M.top - M.bottom, Math.max(160, (w * (yb - ya)) / (xb - xa)));
  const k = Math.min(w / (xb - xa), ht / (yb - ya));
  // centre the data in the plot area while keeping 1 m = 1 m in both directions
  const cx = (xa + xb) / 2;
  const cy = (ya + yb) / 2;
  const x = (v) => w / 2 + (v - cx) * k;
  const y = (v) => ht / 2 - (v - cy) * k;
  const vx = [cx - w / 2 / k, cx + w / 2 / k];
  const vy = [cy - ht / 2 / k, cy + ht / 2 / k];
  const step = niceStep(Math.max(vx[1] - vx[0], vy[1] - vy[0]), 8);
  // one grid step for both axes, so the squares of the floor stay square
  const xt = ticks(vx[0], vx[1], 0, step);
  const yt = ticks(vy[0], vy[1], 0, step);
  xt.values = xt.values.filter((v) => v >= vx[0] && v <= vx[1]);
  yt.values = yt.values.filter((v) => v >= vy[0] && v <= vy[1]);
  const height = ht + M.top + M.bottom;
  const g = s("g", { transform: `translate(${M.left},${M.top})` });
  axes(g, { x, y, xt, yt, w, ht, xLabel: "forward (m)", yLabel: "left (m)" });
  g.append(s("path", { class: "origin", d: `M${x(0) - 6},${y(0)}h12M${x(0)},${y(0) - 6}v12` }));
  const lines = s("g", { class: "tracks" });
  traces.forEach((tr, ti) => {
    tr.paths.forEach((path, pi) => {
      const ok = path.filter((p) => Array.isArray(p) && p.length >= 3 && Number.isFinite(p[1]) && Number.isFinite(p[2]));
      if (ok.length === 0) return;
      const d = ok.map((p, i) => `${i ? "L" : "M"}${x(p[1]).toFixed(1)},${y(p[2]).toFixed(1)}`).join("");
      const last = ok[ok.length - 1];
      lines.append(s("g", { class: "track", "data-trace": ti, "data-trial": pi },
        s("path", { d, fill: "none", stroke: tr.color, "stroke-width": 2, "stroke-opacity": 0.85,
          "stroke-dasharray": pi === 0 ? null : pi === 1 ? "6 3" : "2 3" }),
        s("circle", { cx: x(ok[0][1]), cy: y(ok[0][2]), r: 3.5, fill: "#fff", stroke: tr.color, "stroke-width": 1.5 }),
        s("circle", { cx: x(last[1]), cy: y(last[2]), r: 4, fill: tr.color },
          s("title", {}, `${tr.label}, trial ${pi}: ended ${last[1].toFixed(2)} m forward, ${last[2].toFixed(2)} m left after ${Number(last[0]).toFixed(1)} s`))));
    });
  });
  g.append(lines);
  const items = traces.map((tr) => ({ label: tr.label, color: tr.color }));
  return h("figure", { class: "chart" }, legend(items),
    h("div", { class: "chart-plot" },
      s("svg", { class: "chart-svg", width, height, viewBox: `0 0 ${width} ${height}`, role: "img",
        "aria-label": "ground tracks on the floor plane, seen from above" }, g)),
    h("figcaption", { class: "muted" }, caption));
}

// Draw `draw(width)` into `container` now and again whenever its width changes.
export function mount(container, draw) {
  let last = -1;
  const render = () => {
    const wdt = Math.floor(container.clientWidth);
    if (wdt <= 0 || Math.abs(wdt - last) < 2) return;
    last = wdt;
    container.replaceChildren(draw(wdt));
  };
  const ro = new ResizeObserver(render);
  ro.observe(container);
  render();
  return () => ro.disconnect();
}
