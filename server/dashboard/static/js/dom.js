// Small DOM helpers. Text always goes in through textContent (never innerHTML), so run
// names, error messages and metrics from the server cannot inject markup.

const SVG_NS = "http://www.w3.org/2000/svg";

function apply(el, attrs) {
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "class") el.setAttribute("class", Array.isArray(v) ? v.filter(Boolean).join(" ") : v);
    else if (k === "text") el.textContent = String(v);
    else if (k.startsWith("on") && typeof v === "function") el.addEventListener(k.slice(2), v);
    else if (k === "dataset") Object.assign(el.dataset, v);
    else el.setAttribute(k, v === true ? "" : String(v));
  }
  return el;
}

function append(el, children) {
  for (const c of children.flat(Infinity)) {
    if (c === null || c === undefined || c === false) continue;
    el.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return el;
}

// h("a", {href: "#/x", class: "btn"}, "text", child, [more])
export function h(tag, attrs, ...children) {
  return append(apply(document.createElement(tag), attrs), children);
}

export function s(tag, attrs, ...children) {
  return append(apply(document.createElementNS(SVG_NS, tag), attrs), children);
}

export function replace(el, ...children) {
  el.replaceChildren();
  return append(el, children);
}

// A titled card; `body` is filled later (or now, with children).
export function card(title, ...children) {
  const body = h("div", { class: "card-body" }, ...children);
  const el = h("section", { class: "card" }, title ? h("h2", { class: "card-title" }, title) : null, body);
  el.body = body;
  return el;
}

export function empty(message, ...extra) {
  return h("div", { class: "empty" }, h("p", {}, message), ...extra);
}

export function errorBox(err, what) {
  const msg = err && err.message ? err.message : String(err);
  const code = err && err.status ? ` (HTTP ${err.status}${err.code ? `, ${err.code}` : ""})` : "";
  return h("div", { class: "error", role: "alert" },
    h("strong", {}, what ? `${what}: ` : "Error: "), `${msg}${code}`);
}

// A command shown for copying, e.g. how to start a worker.
export function command(text) {
  return h("pre", { class: "command" }, h("code", {}, text));
}
