// @ts-check
// The HTTP API client: JSON in and out, CSRF header on writes, errors as ApiError.

const BASE = "/api/v1";
const SAFE = new Set(["GET", "HEAD"]);
/** @type {(err: ApiError) => void} */
let onUnauthorized = () => {};

export class ApiError extends Error {
  /**
   * @param {number} status  the HTTP status; 0 means the server could not be reached (offline,
   *   connection refused) or the request was cancelled
   * @param {string} code  the server's error code ("not_found", "already_applied", …)
   * @param {string} message  the server's message in words
   * @param {string | null} [field]  the request field the error is about, if any
   */
  constructor(status, code, message, field = null) {
    super(message);
    this.status = status;
    this.code = code;
    this.field = field;
  }
  /** Worth retrying with the same request (idempotent calls only). */
  get transient() {
    return this.status === 0 || this.status === 502 || this.status === 503 || this.status === 504;
  }
}

/** @param {(err: ApiError) => void} fn  called on a 401 (the session ended), except at sign-in */
export function setUnauthorizedHandler(fn) {
  onUnauthorized = fn;
}

export function csrfToken() {
  const m = document.cookie.match(/(?:^|;\s*)gaitloop_csrf=([^;]*)/);
  return m ? decodeURIComponent(m[1]) : "";
}

/**
 * One API request. The body is sent as JSON, or as it is when `contentType` is given (a file).
 * Resolves with the answer's JSON (null for 204); rejects with an ApiError.
 * @param {string} method
 * @param {string} path  below /api/v1, e.g. "/trials/4"
 * @param {unknown} [body]
 * @param {string} [contentType]  send `body` (a Blob or File) unchanged with this type
 * @returns {Promise<any>} the server's JSON (its shapes: docs/api.md)
 */
export async function request(method, path, body, contentType) {
  /** @type {Record<string, string>} */
  const headers = { Accept: "application/json" };
  if (body !== undefined) headers["Content-Type"] = contentType || "application/json";
  if (!SAFE.has(method)) headers["X-CSRF-Token"] = csrfToken();
  let res;
  try {
    res = await fetch(BASE + path, {
      method,
      headers,
      credentials: "same-origin",
      body: body === undefined ? undefined : contentType ? /** @type {Blob} */ (body) : JSON.stringify(body),
    });
  } catch {
    throw new ApiError(0, "network", "The server cannot be reached. Check the network connection.");
  }
  if (res.status === 204) return null;
  const data = await res.json().catch(() => null);
  if (!res.ok) {
    const e = data?.error || {};
    const err = new ApiError(
      res.status,
      e.code || `http_${res.status}`,
      e.message || `The server answered ${res.status} ${res.statusText}`,
      e.field || null,
    );
    if (res.status === 401 && path !== "/auth/login") onUnauthorized(err);
    throw err;
  }
  return data;
}

export const api = {
  /** @param {string} path */
  get: (path) => request("GET", path),
  /**
   * @param {string} path
   * @param {unknown} [body]
   */
  post: (path, body = {}) => request("POST", path, body),
  /**
   * @param {string} path
   * @param {unknown} [body]
   */
  patch: (path, body = {}) => request("PATCH", path, body),
  /** @param {string} path */
  del: (path) => request("DELETE", path),
  /**
   * POST a file as the request body (a recording, a study zip).
   * @param {string} path
   * @param {Blob} file
   * @param {string} contentType
   */
  upload: (path, file, contentType) => request("POST", path, file, contentType),
  /** @param {string} path */
  url: (path) => BASE + path,
};

/**
 * A short human message for an error (shown in error states and toasts).
 * @param {unknown} err
 */
export function describe(err) {
  if (err instanceof ApiError) {
    if (err.status === 404 && err.code === "not_found" && err.message === "Not Found") {
      return "This server does not offer this function yet.";
    }
    return err.message; // the server names the field in words; the key itself (e.g. "code") helps nobody
  }
  return String(/** @type {any} */ (err)?.message || err);
}

/**
 * Send an idempotent request until it gets an answer: transient failures (offline, 502–504) are
 * retried with the same body — so the same idempotency key — after 0.5, 1, 2, 4, 5, 5 … s and
 * as soon as the browser is online again. Rejects on a definite answer (4xx) or when cancelled.
 * @param {string} method
 * @param {string} path
 * @param {unknown} body
 * @param {{ onRetry?: (err: ApiError, attempt: number) => void, signal?: AbortSignal }} [options]
 * @returns {Promise<any>}
 */
export function sendReliably(method, path, body, { onRetry = () => {}, signal } = {}) {
  return new Promise((resolve, reject) => {
    let attempt = 0;
    /** @type {number | undefined} */
    let timer;
    const again = () => {
      clearTimeout(timer);
      window.removeEventListener("online", again);
      if (signal?.aborted) return reject(new ApiError(0, "cancelled", "cancelled"));
      request(method, path, body).then(resolve, (err) => {
        if (!(err instanceof ApiError) || !err.transient || signal?.aborted) return reject(err);
        attempt += 1;
        onRetry(err, attempt);
        timer = setTimeout(again, Math.min(5000, 500 * 2 ** (attempt - 1)));
        window.addEventListener("online", again, { once: true });
      });
    };
    again();
  });
}
