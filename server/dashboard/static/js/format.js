// Formatting of numbers, times and problem descriptions for display.

export function fitness(v) {
  if (v === null || v === undefined || !Number.isFinite(v)) return "—";
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e5 || a < 1e-3)) return v.toExponential(3);
  return String(Number(v.toPrecision(5)));
}

// Fixed decimals for tables, so columns line up.
export function fixed(v, digits = 4) {
  if (v === null || v === undefined || Number.isNaN(v)) return "—";
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e6 || a < 10 ** -digits)) return v.toExponential(2);
  return v.toFixed(digits);
}

export function int(v) {
  return v === null || v === undefined ? "—" : Number(v).toLocaleString("en-US");
}

export function parseTime(iso) {
  if (!iso) return null;
  const t = Date.parse(iso);
  return Number.isNaN(t) ? null : t;
}

export function ago(iso, now = Date.now()) {
  const t = parseTime(iso);
  if (t === null) return "—";
  let s = Math.max(0, Math.round((now - t) / 1000));
  if (s < 5) return "just now";
  if (s < 60) return `${s} s ago`;
  const m = Math.floor(s / 60);
  if (m < 60) return `${m} min ago`;
  const hrs = Math.floor(m / 60);
  if (hrs < 48) return `${hrs} h ${m % 60} min ago`;
  s = Math.floor(hrs / 24);
  return `${s} days ago`;
}

export function duration(seconds) {
  if (seconds === null || seconds === undefined) return "—";
  if (seconds < 1) return `${Math.round(seconds * 1000)} ms`;
  if (seconds < 60) return `${seconds.toFixed(1)} s`;
  const m = Math.floor(seconds / 60);
  return `${m} min ${Math.round(seconds % 60)} s`;
}

export function localTime(iso) {
  const t = parseTime(iso);
  return t === null ? "" : new Date(t).toLocaleString();
}

export function robot(problem) {
  if (!problem) return "—";
  if (problem.kind === "benchmark") return `${problem.function || "benchmark"} (benchmark)`;
  const r = problem.robot || {};
  if (r.preset) {
    const extra = Object.entries(r).filter(([k]) => k !== "preset");
    return extra.length ? `${r.preset} (${extra.map(([k, v]) => `${k} ${v}`).join(", ")})` : r.preset;
  }
  return "custom body";
}

export function controller(problem) {
  if (!problem || problem.kind === "benchmark") return "—";
  return (problem.controller && problem.controller.type) || "—";
}

export function algorithm(run) {
  return (run.algorithm && run.algorithm.name) || "—";
}

// Evaluations done (and failed or pruned: they also use up budget) against the budget; `used`,
// when given, stands for the run's own (a co-evolution umbrella's: its body runs' evaluations).
export function progress(run, used = null) {
  const c = run.counts || {};
  const done = used ?? (c.done || 0) + (c.failed || 0) + (c.pruned || 0);
  const b = run.budget || {};
  if (b.max_evaluations) {
    return { done, total: b.max_evaluations, label: `${int(done)} / ${int(b.max_evaluations)}` };
  }
  if (b.max_generations) {
    return { done: run.generation || 0, total: b.max_generations,
      label: `gen ${run.generation || 0} / ${b.max_generations}` };
  }
  return { done, total: null, label: `${int(done)} (no budget)` };
}

export function params(vec, max = 4) {
  if (!Array.isArray(vec)) return "—";
  const shown = vec.slice(0, max).map((v) => v.toFixed(2));
  return `[${shown.join(", ")}${vec.length > max ? ", …" : ""}]`;
}

// An axis label for fitness values with the run's unit (run.fitness_unit: its objective's).
export function withUnit(label, unit) {
  return unit ? `${label} (${unit})` : label;
}

// Where runs' problems differ: [{key, values}] over every setting of their problems
// (robot, controller, objective, sim, ...), so a page can say the runs are not comparable.
export function problemDifferences(runs) {
  const flat = runs.map((r) => {
    const out = new Map();
    const walk = (obj, prefix) => {
      for (const [k, v] of Object.entries(obj || {})) {
        const key = prefix ? `${prefix}.${k}` : k;
        if (v && typeof v === "object" && !Array.isArray(v)) walk(v, key);
        else out.set(key, JSON.stringify(v));
      }
    };
    walk(r.problem, "");
    return out;
  });
  const keys = [...new Set(flat.flatMap((m) => [...m.keys()]))].sort();
  return keys.map((key) => ({ key, values: flat.map((m) => (m.has(key) ? JSON.parse(m.get(key)) : undefined)) }))
    .filter((d) => new Set(d.values.map((v) => JSON.stringify(v ?? null))).size > 1);
}

// The names of a run's parameters ({name, unit}, from the API's run.parameters), one per
// coordinate of a vector of length n; p0, p1, ... when the server sent none that fit.
export function parameterNames(run, n) {
  const given = (run && Array.isArray(run.parameters)) ? run.parameters : [];
  if (given.length === n) return given;
  return Array.from({ length: n }, (_, i) => ({ name: `p${i}`, unit: null }));
}

// "name=value" per coordinate, for a tooltip.
export function namedParams(run, vec) {
  if (!Array.isArray(vec)) return "";
  const names = parameterNames(run, vec.length);
  return vec.map((v, i) => `${names[i].name}=${v.toFixed(4)}`).join("\n");
}

export const LIVE_STATUSES = new Set(["created", "running"]);
