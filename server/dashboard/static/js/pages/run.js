// Run: settings, counts, learning curve, latest-generation distribution, ground tracks,
// best evaluations and the best gait. While the run is live the page polls the run and
// refreshes the parts whose data changed, in place.
//
// Only bounded queries are made, so a run with 100,000 evaluations opens as fast as a
// small one: the run, its history (aggregated by the server), the best BEST_N
// evaluations, at most DIST_MAX evaluations of the latest generation, and the artifacts.

import { api, enc, qs } from "../api.js";
import { card, command, empty, errorBox, h, replace } from "../dom.js";
import * as fmt from "../format.js";
import * as coevolution from "./coevolution.js";
import { importanceBars, parallel, slices } from "../analysis.js";
import { mount } from "../charts.js";
import { labels, tagChips } from "./labels.js";
import * as parts from "./parts.js";
import { serverArgs, statusBadge, umbrellaEvaluations, workerCommand } from "./runs.js";

const POLL_MS = 2000;
const BEST_N = 10;
const TRACKS_N = 5;
const HISTORY_MS = 5000;
const BEST_MS = 10000;
// The distribution lists evaluations with fields=summary (no trial metrics, so a few
// hundred bytes each even for a locomotion run): one page of the API's maximum.
const DIST_MAX = { benchmark: 1000, locomotion: 1000 };
// After a run ends the task manager may still upload best.gif; look for it this long.
const GIF_GRACE_MS = 10 * 60 * 1000;
const COEVOLUTION_DOCUMENT = "coevolution.json"; // taskmanager.coevolution.driver.DOCUMENT
// The analysis cards (importance, slices, parallel coordinates) use the run's first
// ANALYSIS_N done evaluations by index: the ones GET /runs/{id}/importance uses
// (protocol.wire.MAX_IMPORTANCE_EVALUATIONS); a live run's are reloaded at most this often.
const ANALYSIS_N = 1000;
const ANALYSIS_MS = 30000;
const MIN_IMPORTANCE = 20; // protocol.wire.MIN_IMPORTANCE_EVALUATIONS

function signature(run) {
  return JSON.stringify([run.status, run.generation, run.counts, run.best && run.best.fitness, run.updated_at]);
}

export async function render(ctx, [runId]) {
  const path = `/runs/${enc(runId)}`;
  const opts = { signal: ctx.signal };
  let run = await api(path, opts);

  const head = h("div", { class: "page-head" });
  const notice = h("div", { class: "notice" });
  const umbrella = h("div", { class: "umbrella" }); // what a co-evolution's umbrella run is
  const summary = card(null);
  let umbrellaCounts = null; // what the counts card shows of an umbrella run (parts.umbrellaCounts)
  const curve = card("Learning curve");
  const dist = card("Fitness distribution");
  const trk = card("Ground tracks of the best evaluations");
  const best = card("Best evaluations");
  const gait = card("Best gait");
  const conf = card("Settings");
  const held = card("Held-out validation");
  const archive = card("Archive of bodies");
  const bodies = card("Best bodies and their learned gaits");
  archive.hidden = true; // shown on a co-evolution's umbrella run
  bodies.hidden = true;
  archive.classList.add("span-2", "archive");
  bodies.classList.add("span-2", "bodies");
  const fails = card("Why evaluations failed");
  // a multi-objective run: its Pareto front, two of its objectives at a time
  const objectives = run.objectives || [];
  const pareto = objectives.length > 1 ? card("Pareto front") : null;
  if (pareto) pareto.classList.add("span-2");
  const labelled = card("Tags and note");
  const imp = card("Parameter importance");
  const sliced = card("Fitness against each parameter");
  const par = card("Parallel coordinates");
  labelled.classList.add("labels");
  for (const c of [imp, sliced, par]) c.classList.add("span-2", "analysis");
  fails.hidden = true; // shown once the run has a failed evaluation
  fails.classList.add("failures");
  curve.classList.add("span-2");
  best.classList.add("span-2");
  held.classList.add("span-2");
  // a benchmark function has no robot: no ground tracks and no gait to show
  const robotic = run.problem?.kind !== "benchmark";
  // the failures card sits between the counts and the charts, full width, when there are any
  replace(ctx.root, head, notice, umbrella, summary, fails, h("div", { class: "grid" },
    [pareto, ...(robotic ? [archive, curve, bodies, dist, trk, best, imp, sliced, par, held, gait, conf, labelled]
      : [curve, dist, conf, labelled, best, imp, sliced, par, held])]));

  const unmounts = new Map(); // card -> function that stops its chart's resize observer
  ctx.onClose(() => { for (const u of unmounts.values()) if (u) u(); });
  const setChart = (c, fn) => {
    const old = unmounts.get(c);
    if (old) old();
    const target = h("div", { class: "chart-host" });
    replace(c.body, target);
    const u = fn(target);
    unmounts.set(c, u);
    return u;
  };

  const drawHead = () => {
    const cancel = fmt.LIVE_STATUSES.has(run.status)
      ? h("button", { type: "button", class: "btn btn-danger", onclick: async () => {
        if (!window.confirm(`Cancel run “${run.name || run.id}”? Pending jobs will not be handed out any more.`)) return;
        try {
          run = await api(path, { method: "PATCH", body: { status: "cancelled" }, signal: ctx.signal });
          refresh(true);
        } catch (err) {
          replace(notice, errorBox(err, "Could not cancel the run"));
        }
      } }, "Cancel run")
      : null;
    replace(head,
      h("div", {}, h("p", { class: "crumbs" }, h("a", { href: "#/runs" }, "Runs"), " / ", run.id,
        run.validates ? h("span", { class: "validates" }, " · held-out trials of run ",
          h("a", { href: `#/runs/${enc(run.validates)}` }, run.validates)) : null),
        h("h1", {}, run.name || run.id, " ", statusBadge(run.status))),
      h("div", { class: "head-meta" },
        h("span", { title: fmt.localTime(run.created_at) }, `created ${fmt.ago(run.created_at)}`),
        h("span", { title: fmt.localTime(run.updated_at) }, `updated ${fmt.ago(run.updated_at)}`),
        fmt.LIVE_STATUSES.has(run.status) ? h("span", { class: "live" }, "live") : null,
        run.archived ? h("span", { class: "badge archived" }, "archived") : null,
        tagChips(run.tags),
        cancel));
    replace(summary.body, umbrellaCounts ? parts.umbrellaCounts(run, umbrellaCounts) : parts.counts(run));
    replace(conf.body, parts.settings(run));
    // redrawn only when the labels change, so a note being typed survives the polls
    const sig = JSON.stringify([run.tags, run.note, run.archived, fmt.LIVE_STATUSES.has(run.status)]);
    if (sig !== labelsShown) {
      labelsShown = sig;
      labels(labelled.body, run, { signal: ctx.signal,
        changed: (next) => { run = next; drawHead(); },
        deleted: () => { location.hash = "#/runs"; } });
    }
  };
  let labelsShown = null;

  // importance, slices and parallel coordinates, from the run's first ANALYSIS_N done evaluations
  let analysisShown = { done: null, at: 0 };
  const analysisDue = () => (run.counts?.done || 0) !== analysisShown.done
    && (analysisShown.done === null || Date.now() - analysisShown.at >= ANALYSIS_MS);
  const loadAnalysis = async () => {
    const done = run.counts?.done || 0;
    analysisShown = { done, at: Date.now() };
    if (done === 0) {
      for (const c of [imp, sliced, par]) replace(c.body, empty("These charts appear when evaluations are done."));
      return;
    }
    const page = await api(`${path}/evaluations${qs({ status: "done", sort: "index", limit: ANALYSIS_N, fields: "summary" })}`, opts);
    const pts = page.evaluations.filter((e) => Number.isFinite(e.fitness)).map((e) => ({ index: e.index, params: e.params, fitness: e.fitness }));
    const params = fmt.parameterNames(run, run.dimension);
    const bestIndex = pts.reduce((b, e) => (b === null || e.fitness > b.fitness ? e : b), null)?.index ?? null;
    const shown = h("p", { class: "muted" }, pts.length < done
      ? `The first ${fmt.int(pts.length)} of ${fmt.int(done)} done evaluations (by index).`
      : `${fmt.int(pts.length)} done evaluations.`);
    setChart(sliced, (t) => mount(t, (w) => slices(w, params, pts, { unit: run.fitness_unit, best: bestIndex })));
    sliced.body.append(shown.cloneNode(true));
    setChart(par, (t) => mount(t, (w) => parallel(w, params, pts, { unit: run.fitness_unit, best: bestIndex })));
    par.body.append(shown.cloneNode(true));
    sliced.body.dataset.points = par.body.dataset.points = String(pts.length);
    if (done < MIN_IMPORTANCE) {  // asked anyway the server would answer 409 too_few_evaluations
      replace(imp.body, empty(`${fmt.int(done)} done evaluation${done === 1 ? "" : "s"}; parameter importance needs at least ${MIN_IMPORTANCE}.`));
      return;
    }
    try {
      const found = await api(`${path}/importance`, opts);
      setChart(imp, (t) => mount(t, (w) => importanceBars(w, found.parameters)));
      imp.body.append(h("p", { class: "muted" }, `Share of the fitness's variance each parameter explains (fANOVA, Optuna's, `
        + `seeded with the run's seed) over ${fmt.int(found.evaluations)} of ${fmt.int(found.done)} done evaluations. `,
      "In a terminal: ", h("code", {}, `modgait runs importance ${run.id}`)));
      imp.body.dataset.ranked = found.parameters.map((p) => p.name).join(" ");
    } catch (err) {
      if (err.name === "AbortError" || err.status !== 409) throw err;
      replace(imp.body, empty(err.message));
    }
  };

  let lastLatest = null; // [generation, evaluations] of the distribution shown
  let workersAlive = null;

  const loadHistory = async () => {
    const hist = await api(`${path}/history`, opts);
    const gens = hist.generations || [];
    if (gens.length === 0) {
      if ((run.counts?.pending || 0) > 0) {
        try {
          const w = await api("/workers", opts);
          workersAlive = (w.workers || []).filter((x) => x.alive).length;
        } catch (err) {
          if (err.name === "AbortError") throw err;
        }
      }
      if (umbrellaDoc && umbrellaView?.curve?.length) {
        curve.body.dataset.points = "0";
        return; // the umbrella's card shows the outer loop's curve (showView)
      }
      replace(curve.body, umbrellaDoc ? umbrellaCurve() : parts.waitingForWorkers(run, workerCommand(), workersAlive,
        `modgait resume ${run.id} ${serverArgs()}`));
      replace(dist.body, empty(nothingSucceeded(run)
        ? "No evaluation succeeded, so there is no fitness to show."
        : "The distribution appears when the first generation is done."));
      curve.body.dataset.points = "0";
      return;
    }
    setChart(curve, (t) => parts.learningCurve(t, gens, run.fitness_unit));
    curve.body.dataset.points = String(gens.length);
    const latest = gens[gens.length - 1];
    const key = JSON.stringify([latest.generation, latest.evaluations]);
    if (key === lastLatest) return;
    const limit = Math.max(1, Math.min(robotic ? DIST_MAX.locomotion : DIST_MAX.benchmark, latest.evaluations));
    const page = await api(`${path}/evaluations${qs({ generation: latest.generation, status: "done", sort: "index", limit, fields: "summary" })}`, opts);
    const values = page.evaluations.map((e) => e.fitness).filter(Number.isFinite);
    dist.querySelector(".card-title").textContent =
      `Fitness distribution, generation ${latest.generation}`;
    setChart(dist, (t) => parts.distribution(t, values, run.fitness_unit));
    dist.body.append(h("p", { class: "muted" }, values.length < latest.evaluations
      ? `${fmt.int(values.length)} of ${fmt.int(latest.evaluations)} evaluations shown`
      : `${fmt.int(values.length)} evaluations, ${fmt.fitness(latest.worst)} to ${fmt.fitness(latest.best)}`));
    lastLatest = key;
  };

  // the axes chosen for the front (objective indices), kept across refreshes
  const axes = { x: 0, y: 1 };
  let frontShown = null;
  const loadFront = async () => {
    const front = await api(`${path}/front`, opts);
    frontShown = front;
    drawFront();
  };
  const drawFront = () => {
    const front = frontShown;
    if (!front) return;
    if (front.evaluations === 0) {
      replace(pareto.body, empty("The front appears when the first evaluation is done."));
      return;
    }
    const pick = (key) => h("label", { class: "axis-pick" }, `${key} axis `, h("select", {
      name: `front-${key}`, onchange: (ev) => { axes[key] = Number(ev.target.value); drawFront(); } },
    objectives.map((o, k) => h("option", { value: k, selected: axes[key] === k }, fmt.withUnit(o.name, o.unit)))));
    setChart(pareto, (t) => parts.paretoFront(t, front, axes.x, axes.y));
    pareto.body.dataset.front = String(front.front_size);
    pareto.body.append(h("p", { class: "muted" },
      `${fmt.int(front.front_size)} of ${fmt.int(front.evaluations)} evaluations on the front (every objective is `
      + "maximised: energy is −J); the best in the other cards is the first objective's. ",
      objectives.length > 2 ? [pick("x"), " ", pick("y")] : null));
  };

  const loadBest = async () => {
    const page = await api(`${path}/evaluations${qs({ status: "done", sort: "-fitness", limit: BEST_N })}`, opts);
    const evs = page.evaluations;
    if (evs.length === 0) {
      replace(best.body, empty(nothingSucceeded(run) ? "No evaluation succeeded." : "No evaluation is done yet."));
      replace(trk.body, empty("Ground tracks appear when the first evaluations are done."));
      return;
    }
    replace(best.body, parts.bestTable(evs, run), h("p", { class: "muted" },
      "Fitness is the ", h("code", {}, run.aggregate), ` of the ${run.trials} trials. Click a row for the full evaluation.`),
    downloads(run, notice));
    if (!robotic) return;
    const shown = evs.slice(0, TRACKS_N);
    const u = setChart(trk, (t) => parts.groundTracks(t, shown, (ev, i) => `#${i + 1} · ${fmt.fitness(ev.fitness)}`));
    if (u === null) {
      replace(trk.body, empty("The best evaluations' trials carry no ground track (metrics.path). Workers of this version send it with every locomotion trial."));
    }
  };

  // the run's held-out validations (docs/api.md, "Validations"): read once the run has ended
  const loadValidations = async () => {
    if (run.validates) {
      replace(held.body, empty("This run is the held-out validation of another run: its evaluations are held-out trials."));
      return;
    }
    const list = (await api(`${path}/validations`, opts)).validations || [];
    replace(held.body, list.length ? parts.validations(list) : empty(fmt.LIVE_STATUSES.has(run.status)
      ? "When the run has ended, re-evaluate its best vectors on held-out trials with:"
      : "The best fitness is the highest of many noisy evaluations, so it is optimistic. Score the best on held-out trials with:",
    command(`modgait validate ${run.id} ${serverArgs()}`)));
    held.body.dataset.validations = String(list.length);
  };

  let failuresShown = null; // the failed count the card shows
  const loadFailures = async () => {
    const failed = run.counts?.failed || 0;
    if (failed === failuresShown) return;
    if (failed === 0) {
      fails.hidden = true;
    } else {
      const report = await api(`${path}/failures`, opts);
      replace(fails.body, parts.failures(report));
      fails.hidden = false;
    }
    failuresShown = failed;
  };

  // A co-evolution's umbrella run has no evaluations of its own: its bodies learn in body
  // runs, the best of which its document (coevolution.json) names.
  let umbrellaDoc = null;
  let umbrellaView = null; // coevolution-archive.json: the archive grid, best bodies and outer curve
  let viewKey = null;
  const gifUrls = [];
  ctx.onClose(() => { for (const u of gifUrls) URL.revokeObjectURL(u); });
  const showView = async () => {
    const view = await api(`${path}/artifacts/${coevolution.VIEW_ARTIFACT}`, opts);
    const key = JSON.stringify([view.evaluations, view.curve.length, view.elites.map((e) => [e.run_id, e.held_out?.score ?? null])]);
    if (key === viewKey) return;
    viewKey = key;
    umbrellaView = view;
    archive.hidden = false;
    bodies.hidden = false;
    setChart(archive, (t) => coevolution.archive(t, view));
    coevolution.bestBodies(bodies.body, view, { signal: ctx.signal, gifUrls, serverArgs: serverArgs() });
    curve.querySelector(".card-title").textContent = "Learning curve of the outer loop";
    if (view.curve.length) setChart(curve, (t) => coevolution.outerCurve(t, view.curve, run.fitness_unit));
  };
  const umbrellaCurve = () => empty("An umbrella run's evaluations are its body runs'; the outer loop's learning curve is printed by:",
    command(`modgait runs show ${run.id} ${serverArgs()}`));
  const showUmbrella = async () => {
    const doc = await api(`${path}/artifacts/${COEVOLUTION_DOCUMENT}`, opts);
    umbrellaDoc = doc;
    // not "has the task manager posted a generation?": an umbrella never posts one itself
    if (curve.body.dataset.points === "0" && !umbrellaView?.curve?.length) replace(curve.body, umbrellaCurve());
    // its evaluations are its body runs': the cards of a run's own evaluations stay empty
    for (const c of [dist, trk, best, held]) c.hidden = true;
    const told = (doc.told || []).filter((t) => Number.isFinite(t.fitness));
    const top = told.reduce((a, t) => (a === null || t.fitness > a.fitness ? t : a), null);
    umbrellaCounts = { finished: (doc.told || []).length, learning: (doc.pending?.runs || []).length,
      evaluations: await umbrellaEvaluations(doc, opts), best: top ? top.fitness : null };
    replace(summary.body, parts.umbrellaCounts(run, umbrellaCounts));
    replace(umbrella, h("p", {},
      `This is the umbrella run of a co-evolution (${doc.config?.loop || "?"}): it has no evaluations of its own; `
        + `its bodies learn in body runs (${(doc.told || []).length} finished, ${doc.evaluations ?? 0} evaluations). `,
      top ? ["Best body run: ", h("a", { href: `#/runs/${enc(top.run_id)}`, class: "best-body-run" }, top.run_id),
        ` (fitness ${fmt.fitness(top.fitness)}).`] : "No body run has been scored yet."));
  };

  let gifUrl = null;
  let gifShown = false;
  ctx.onClose(() => { if (gifUrl) URL.revokeObjectURL(gifUrl); });
  const loadArtifacts = async () => {
    const list = await api(`${path}/artifacts`, opts);
    const items = list.artifacts || [];
    const gif = items.find((a) => a.name === "best.gif");
    if (items.some((a) => a.name === COEVOLUTION_DOCUMENT)) await showUmbrella();
    if (items.some((a) => a.name === coevolution.VIEW_ARTIFACT)) await showView();
    const others = items.filter((a) => a.name !== "best.gif");
    const links = others.length ? h("ul", { class: "artifacts" }, others.map((a) => h("li", {},
      h("a", { href: `/api/v1/runs/${enc(run.id)}/artifacts/${enc(a.name)}`, class: "artifact-link",
        onclick: (ev) => { ev.preventDefault(); download(run.id, a.name, notice); } }, a.name),
      h("span", { class: "muted" }, ` ${fmtBytes(a.size)}`)))) : null;
    if (gif && !gifShown) {
      const blob = await api(`${path}/artifacts/best.gif`, { ...opts, blob: true, accept: "image/gif" });
      if (gifUrl) URL.revokeObjectURL(gifUrl);
      gifUrl = URL.createObjectURL(blob);
      gifShown = true;
      replace(gait.body, h("img", { class: "gait", src: gifUrl, alt: `animation of the best gait of run ${run.name || run.id}` }),
        h("p", { class: "muted" }, `best.gif, ${fmtBytes(gif.size)}`), links);
    } else if (!gif) {
      const msg = empty(fmt.LIVE_STATUSES.has(run.status)
          ? "The best gait is rendered when the run finishes. To render the current best now:"
          : "No gait has been rendered for this run. Render and upload the best one with:",
        command(`modgait render ${run.id} ${serverArgs()} --upload`));
      replace(gait.body, msg, links);
    }
    return Boolean(gif);
  };

  let lastSig = null;
  let hasGif = false;
  // While workers finish trials the run changes on every poll. The history and the best
  // table (whose trials carry ground tracks) are then refreshed at once when a generation
  // or the best changes, and otherwise at most every HISTORY_MS / BEST_MS.
  let shown = { generation: null, status: null, bestId: null, history: 0, best: 0 };
  let stale = { history: true, best: true }; // the run changed since these were loaded
  const refresh = async (force = false) => {
    const sig = signature(run);
    drawHead();
    if (sig !== lastSig) stale = { history: true, best: true };
    lastSig = sig;
    const now = Date.now();
    const bestId = run.best ? run.best.evaluation_id : null;
    const turned = run.generation !== shown.generation || run.status !== shown.status;
    const jobs = [];
    if (force || turned || (stale.history && now - shown.history >= HISTORY_MS)) {
      jobs.push(loadHistory());
      if (pareto) jobs.push(loadFront());
      shown.history = now;
      stale.history = false;
    }
    if (force || turned || bestId !== shown.bestId || (stale.best && now - shown.best >= BEST_MS)) {
      jobs.push(loadBest(), loadValidations());
      shown.best = now;
      stale.best = false;
    }
    shown = { ...shown, generation: run.generation, status: run.status, bestId };
    if ((run.counts?.failed || 0) !== failuresShown) jobs.push(loadFailures());
    if (analysisDue()) jobs.push(loadAnalysis());
    if (jobs.length === 0) return;
    if (robotic && !hasGif) jobs.push(loadArtifacts().then((g) => { hasGif = g; }));
    const results = await Promise.allSettled(jobs);
    const failed = results.filter((r) => r.status === "rejected").map((r) => r.reason);
    const abort = failed.find((e) => e.name === "AbortError");
    if (abort) throw abort;
    replace(notice, failed.length ? errorBox(failed[0], "Part of the run could not be loaded") : null);
  };

  await refresh(true);
  let endedAt = null;
  let tick = 0;
  await ctx.every(POLL_MS, async () => {
    tick += 1;
    // the page was just drawn: the first poll waits one period
    if (tick > 1) {
      try {
        run = await api(path, opts);
      } catch (err) {
        if (err.name === "AbortError") throw err;
        replace(notice, errorBox(err, "Lost contact with the server; retrying"));
        return true;
      }
      await refresh();
    }
    if (fmt.LIVE_STATUSES.has(run.status)) return true;
    // ended: the run no longer changes, but its gif may still be on its way
    endedAt ??= fmt.parseTime(run.updated_at) || Date.now();
    if (robotic && !hasGif && Date.now() - endedAt < GIF_GRACE_MS) {
      if (tick % 5 === 0) hasGif = await loadArtifacts();
      return !hasGif;
    }
    return false;
  });
}

// Every evaluation that finished failed, and none is left to run.
function nothingSucceeded(run) {
  const c = run.counts || {};
  return (c.failed || 0) > 0 && !(c.done || 0) && !(c.pending || 0) && !(c.running || 0);
}

// Every evaluation of the run as a file: the server's export, fetched with the token.
// (Per trial, with every metric as a column, or as Parquet: `modgait runs export`.)
const EXPORTS = [
  { format: "csv", label: "Download CSV", title: "one row per evaluation: fitness, each trial's fitness and seed, parameters" },
  { format: "jsonl", label: "Download JSON lines", title: "every evaluation with its trials and their metrics, one JSON object per line" },
];

function downloads(run, notice) {
  return h("div", { class: "downloads" },
    EXPORTS.map((e) => h("button", { type: "button", class: "btn", title: e.title, dataset: { export: e.format },
      onclick: async (ev) => {
        const btn = ev.currentTarget;
        btn.disabled = true;
        const size = await download(run.id, `run-${run.id}.${e.format}`, notice,
          `/runs/${enc(run.id)}/export${qs({ format: e.format })}`);
        btn.disabled = false;
        if (size !== null) btn.dataset.bytes = String(size);
      } }, e.label)),
    h("a", { href: `#/compare?runs=${enc(run.id)}`, class: "btn" }, "Compare with other runs"),
    h("span", { class: "muted" }, "per trial, or Parquet: ", h("code", {}, `modgait runs export ${run.id}`)));
}

function fmtBytes(n) {
  if (!Number.isFinite(n)) return "";
  if (n < 1024) return `${n} B`;
  if (n < 1024 * 1024) return `${(n / 1024).toFixed(1)} kB`;
  return `${(n / 1024 / 1024).toFixed(1)} MB`;
}

// Artifacts and exports need the bearer token, so they are fetched and saved from memory.
// Returns the size in bytes, or null when the download failed (the notice says why).
async function download(runId, name, notice, path = `/runs/${enc(runId)}/artifacts/${enc(name)}`) {
  try {
    const blob = await api(path, { blob: true, accept: "*/*" });
    const url = URL.createObjectURL(blob);
    const a = h("a", { href: url, download: name });
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 10000);
    return blob.size;
  } catch (err) {
    replace(notice, errorBox(err, `Could not download ${name}`));
    return null;
  }
}
