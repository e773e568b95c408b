// Client of the public v1 API. Every request of the dashboard goes through `api()`.
//
// Auth: when the server answers 401 the user is asked for the token once (one dialog even
// if several requests fail together); it is kept in sessionStorage and sent as a bearer
// token from then on. A token the server rejects is dropped and asked for again.

const BASE = "/api/v1";
const TOKEN_KEY = "modgait.token";

export class ApiError extends Error {
  constructor(status, code, message, details) {
    super(message);
    this.name = "ApiError";
    this.status = status;
    this.code = code;
    this.details = details;
  }
}

export function hasToken() {
  return Boolean(sessionStorage.getItem(TOKEN_KEY));
}

let pendingPrompt = null;

function promptForToken(rejected) {
  if (pendingPrompt) return pendingPrompt;
  pendingPrompt = new Promise((resolve) => {
    const dialog = document.getElementById("token-dialog");
    const form = document.getElementById("token-form");
    const input = document.getElementById("token-input");
    const reason = document.getElementById("token-reason");
    const cancel = document.getElementById("token-cancel");
    if (rejected) {
      reason.textContent = "The server rejected the token this tab had. Enter the token the server was started with.";
      reason.classList.add("error");
    }
    input.value = "";
    const finish = (token) => {
      form.removeEventListener("submit", onSubmit);
      cancel.removeEventListener("click", onCancel);
      dialog.removeEventListener("cancel", onCancel);
      if (dialog.open) dialog.close();
      pendingPrompt = null;
      resolve(token);
    };
    const onSubmit = (ev) => {
      ev.preventDefault();
      const token = input.value.trim();
      if (token) finish(token);
    };
    const onCancel = (ev) => {
      ev.preventDefault();
      finish(null);
    };
    form.addEventListener("submit", onSubmit);
    cancel.addEventListener("click", onCancel);
    dialog.addEventListener("cancel", onCancel);
    dialog.showModal();
    input.focus();
  });
  return pendingPrompt;
}

async function send(path, { method = "GET", body, signal, accept = "application/json" }) {
  const headers = { Accept: accept };
  const token = sessionStorage.getItem(TOKEN_KEY);
  if (token) headers.Authorization = `Bearer ${token}`;
  const init = { method, headers, signal, cache: "no-store" };
  if (body !== undefined) {
    headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  try {
    return { resp: await fetch(BASE + path, init), token };
  } catch (err) {
    if (err.name === "AbortError") throw err;
    throw new ApiError(0, "network_error",
      `Could not reach the modgait server at ${location.origin} (${err.message}). Is it still running?`);
  }
}

async function errorFrom(resp) {
  let payload = null;
  try {
    payload = await resp.json();
  } catch {
    // not JSON (a proxy's error page, say): fall through to the status line
  }
  const e = payload && payload.error;
  if (e && typeof e.message === "string") {
    return new ApiError(resp.status, e.code || "error", e.message, e.details);
  }
  return new ApiError(resp.status, "http_error",
    `The server answered ${resp.status} ${resp.statusText || ""}`.trim() + ".");
}

// Fetch `path` (below /api/v1) and return the parsed JSON, or a Blob when `blob` is set.
export async function api(path, opts = {}) {
  for (let attempt = 0; attempt < 3; attempt += 1) {
    const { resp, token } = await send(path, opts);
    if (resp.status === 401) {
      const rejected = Boolean(token);
      if (rejected) sessionStorage.removeItem(TOKEN_KEY);
      const entered = await promptForToken(rejected);
      if (!entered) {
        throw new ApiError(401, "unauthorized",
          "This server needs a token and none was given. Reload the page to enter it.");
      }
      sessionStorage.setItem(TOKEN_KEY, entered);
      continue;
    }
    if (!resp.ok) throw await errorFrom(resp);
    if (opts.blob) return resp.blob();
    return resp.json();
  }
  throw new ApiError(401, "unauthorized", "The server kept rejecting the token.");
}

// Query string from an object, leaving out null/undefined/empty values.
export function qs(params) {
  const parts = [];
  for (const [k, v] of Object.entries(params)) {
    if (v === null || v === undefined || v === "") continue;
    parts.push(`${encodeURIComponent(k)}=${encodeURIComponent(String(v))}`);
  }
  return parts.length ? `?${parts.join("&")}` : "";
}

export const enc = encodeURIComponent;
