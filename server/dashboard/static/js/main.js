// Router of the single-page dashboard. Routes live in the URL fragment:
//   #/runs[?status=running]   #/runs/<run_id>   #/evaluations/<evaluation_id>   #/workers
//   #/compare?runs=<id>,<id>[&x=generations]
// Each page gets a context whose AbortSignal fires when the user navigates away, which
// cancels its requests and stops its polling loops.

import { errorBox, h, replace } from "./dom.js";
import * as comparePage from "./pages/compare.js";
import * as evaluationPage from "./pages/evaluation.js";
import * as runPage from "./pages/run.js";
import * as runsPage from "./pages/runs.js";
import * as workersPage from "./pages/workers.js";

const ROUTES = [
  { re: /^\/?(?:runs)?\/?$/, page: runsPage, nav: "runs" },
  { re: /^\/runs\/([^/]+)$/, page: runPage, nav: "runs" },
  { re: /^\/evaluations\/([^/]+)$/, page: evaluationPage, nav: "runs" },
  { re: /^\/workers\/?$/, page: workersPage, nav: "workers" },
  { re: /^\/compare\/?$/, page: comparePage, nav: "compare" },
];

let current = null;

function parseHash() {
  const raw = location.hash.replace(/^#/, "") || "/runs";
  const [path, query = ""] = raw.split("?");
  return { path, query: new URLSearchParams(query) };
}

class PageContext {
  constructor(root) {
    this.root = root;
    this.controller = new AbortController();
    this.signal = this.controller.signal;
    this.cleanups = [];
  }

  get alive() {
    return !this.signal.aborted;
  }

  onClose(fn) {
    this.cleanups.push(fn);
  }

  // Run `fn` now and then every `ms` after it settles, until the page closes or `fn`
  // returns false. Hidden tabs are checked less often; errors are left to `fn`.
  every(ms, fn) {
    let timer = null;
    const loop = async () => {
      if (!this.alive) return;
      let again = true;
      try {
        again = (await fn()) !== false;
      } catch (err) {
        if (err.name === "AbortError") return;
        console.warn("poll failed", err);
      }
      if (again && this.alive) timer = setTimeout(loop, document.hidden ? ms * 5 : ms);
    };
    this.onClose(() => clearTimeout(timer));
    return loop();
  }

  close() {
    this.controller.abort();
    for (const fn of this.cleanups) fn();
  }
}

async function route() {
  if (current) current.close();
  const { path, query } = parseHash();
  const root = document.getElementById("app");
  const match = ROUTES.map((r) => ({ r, m: path.match(r.re) })).find((x) => x.m);
  for (const a of document.querySelectorAll("[data-nav]")) {
    a.classList.toggle("active", Boolean(match && a.dataset.nav === match.r.nav));
  }
  const ctx = new PageContext(root);
  current = ctx;
  if (!match) {
    replace(root, h("h1", {}, "Page not found"),
      h("p", {}, `Nothing lives at #${path}. `, h("a", { href: "#/runs" }, "Go to the runs.")));
    return;
  }
  try {
    await match.r.page.render(ctx, match.m.slice(1).map(decodeURIComponent), query);
  } catch (err) {
    if (err.name === "AbortError" || !ctx.alive) return;
    replace(root, errorBox(err, "Could not show this page"));
  }
}

window.addEventListener("hashchange", route);
route();
