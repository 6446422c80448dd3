// @ts-check
// Live event streams (Server-Sent Events) that survive lost connections and reconnect storms.
//
// The stream is read with fetch() rather than EventSource: EventSource hides the status and
// headers of a refused connection and reconnects on its own schedule, the same for every browser.
// Here every reconnect — after an error, a refusal or a dropped connection — waits an
// exponentially growing delay with random jitter (up to 30 s), or the server's Retry-After when
// it refused the connection (503 while many streams connect at once, e.g. after a restart), so
// that browsers do not all come back in the same moment. The delay starts over once a stream is
// open. Each reconnect sends Last-Event-ID (the id of the last persisted event received), and the
// server replays exactly the persisted events that were missed. Ephemeral events (measurements)
// carry no id.
//
// A view that keeps a resource's state (the live trial) may rather start over than catch up:
// with `resume: false` every connection — the first and each reconnect — sends no Last-Event-ID,
// so the server begins it with a `state` event (the whole state, read together with the id of
// the stream's last event) and then sends every newer event; resync() starts such a connection
// at once. No state read apart from the stream, and no merging of the two.

import { api } from "./api.js";

export const CONNECTION = { connecting: "connecting", live: "live", lost: "lost", closed: "closed" };

/** Reconnect delays (ms): the first retry, the cap, and the shortest wait when the server asks. */
export const BACKOFF = { baseMs: 1000, capMs: 30000, minMs: 250 };

/**
 * The wait before reconnect attempt `failures` (1, 2, …): Retry-After (seconds) when the server
 * sent one, plus up to a second of jitter; else "full jitter" over an exponentially growing
 * window, min(cap, base · 2^(failures−1)).
 * @param {number} failures
 * @param {string | null} [retryAfter]  the Retry-After header of a refused connection
 * @param {() => number} [random]
 */
export function reconnectDelay(failures, retryAfter = null, random = Math.random) {
  const seconds = Number.parseFloat(retryAfter ?? "");
  if (Number.isFinite(seconds) && seconds >= 0) {
    return Math.min(BACKOFF.capMs, seconds * 1000 + random() * 1000);
  }
  const window = Math.min(BACKOFF.capMs, BACKOFF.baseMs * 2 ** Math.min(Math.max(failures - 1, 0), 10));
  return Math.max(BACKOFF.minMs, random() * window);
}

export class LiveStream {
  /**
   * @param {string} path  API path of the stream, e.g. "/trials/4/events"
   * @param {string[]} kinds  event names to listen for
   * @param {(kind: string, data: any, id: string) => void} onEvent
   * @param {(status: string) => void} [onStatus]  one of CONNECTION's values, on every change
   * @param {{ resume?: boolean }} [options]  resume (default true): reconnect with Last-Event-ID
   *   and get the missed events; false: every connection starts with a fresh `state` event
   */
  constructor(path, kinds, onEvent, onStatus = () => {}, { resume = true } = {}) {
    this.path = path;
    this.kinds = new Set(kinds);
    this.onEvent = onEvent;
    this.onStatus = onStatus;
    this.resume = resume;
    /** @type {string | null} the id of the last persisted event received */
    this.lastId = null;
    /** @type {AbortController | null} the current connection */
    this.abort = null;
    /** @type {string | null} */
    this.status = null;
    /** @type {number | undefined} */
    this.retry = undefined;
    this.failures = 0;
    this.wasLive = false;
    this.closed = false;
    this.onOffline = () => this.lose();
    this.onOnline = () => this.open();
    window.addEventListener("offline", this.onOffline);
    window.addEventListener("online", this.onOnline);
    this.open();
  }

  /** @param {string} status */
  setStatus(status) {
    if (status === this.status) return;
    this.status = status;
    this.onStatus(status);
  }

  /**
   * Connect now (closing the current connection, if any).
   * @param {boolean} [quietly]  keep the reported status (a resync, not a lost connection)
   */
  open(quietly = false) {
    if (this.closed) return;
    clearTimeout(this.retry);
    this.abort?.abort();
    const abort = new AbortController();
    this.abort = abort;
    if (!quietly) this.setStatus(this.wasLive ? CONNECTION.lost : CONNECTION.connecting);
    this.run(abort).then(
      (retryAfter) => this.ended(abort, retryAfter),
      () => this.ended(abort, null),
    );
  }

  /**
   * Start over from the server's state: a new connection without Last-Event-ID, which begins
   * with a `state` event. Events of the connection it replaces are no longer delivered.
   */
  resync() {
    this.lastId = null;
    this.open(true);
  }

  /**
   * One connection: resolves when it ends, with the server's Retry-After if it refused.
   * @param {AbortController} abort
   * @returns {Promise<string | null>}
   */
  async run(abort) {
    /** @type {Record<string, string>} */
    const headers = { Accept: "text/event-stream" };
    if (this.resume && this.lastId !== null) headers["Last-Event-ID"] = this.lastId;
    const res = await fetch(api.url(this.path), {
      headers,
      credentials: "same-origin",
      cache: "no-store",
      signal: abort.signal,
    });
    if (!res.ok || !res.body) {
      res.body?.cancel().catch(() => {});
      return res.headers.get("Retry-After");
    }
    this.failures = 0;
    this.wasLive = true;
    this.setStatus(CONNECTION.live);
    await this.read(res.body, abort);
    return null;
  }

  /**
   * Parse the event stream (https://html.spec.whatwg.org/#event-stream-interpretation).
   * @param {ReadableStream<Uint8Array<ArrayBuffer>>} body
   * @param {AbortController} abort
   */
  async read(body, abort) {
    const reader = body.pipeThrough(new TextDecoderStream()).getReader();
    let buffer = "";
    let kind = "";
    /** @type {string[]} */
    let data = [];
    /** @type {string | null} */
    let id = null;
    for (;;) {
      const { value, done } = await reader.read();
      if (done || abort.signal.aborted) return;
      buffer += value;
      const lines = buffer.split("\n"); // the server ends lines with CRLF
      buffer = lines.pop() ?? ""; // an incomplete last line waits for more
      for (const raw of lines) {
        const line = raw.endsWith("\r") ? raw.slice(0, -1) : raw;
        if (line === "") {
          if (id !== null) this.lastId = id; // the last event id, kept across events without one
          if (data.length && this.kinds.has(kind || "message"))
            this.dispatch(kind || "message", data.join("\n"), abort);
          kind = "";
          data = [];
          id = null;
          continue;
        }
        if (line.startsWith(":")) continue; // a keep-alive comment
        const colon = line.indexOf(":");
        const field = colon < 0 ? line : line.slice(0, colon);
        let val = colon < 0 ? "" : line.slice(colon + 1);
        if (val.startsWith(" ")) val = val.slice(1);
        if (field === "event") kind = val;
        else if (field === "data") data.push(val);
        else if (field === "id" && !val.includes("\0")) id = val;
      }
    }
  }

  /**
   * @param {string} kind
   * @param {string} text
   * @param {AbortController} abort  the connection it came on (a replaced one's are dropped)
   */
  dispatch(kind, text, abort) {
    if (abort !== this.abort) return;
    let data;
    try {
      data = JSON.parse(text);
    } catch {
      return;
    }
    this.onEvent(kind, data, this.lastId ?? "");
  }

  /**
   * A connection ended (refused, failed or dropped): reconnect later, unless replaced or closed.
   * @param {AbortController} abort
   * @param {string | null} retryAfter
   */
  ended(abort, retryAfter) {
    if (abort !== this.abort || this.closed) return;
    this.abort = null;
    this.setStatus(CONNECTION.lost);
    this.scheduleReopen(retryAfter);
  }

  /** @param {string | null} [retryAfter] */
  scheduleReopen(retryAfter = null) {
    clearTimeout(this.retry);
    this.failures += 1;
    this.retry = setTimeout(
      () => {
        if (navigator.onLine !== false) this.open();
        else this.scheduleReopen();
      },
      reconnectDelay(this.failures, retryAfter),
    );
  }

  /** The connection is gone (offline, or dropped on purpose): close it and come back later. */
  lose() {
    if (this.closed) return;
    const abort = this.abort;
    this.abort = null;
    abort?.abort();
    this.setStatus(CONNECTION.lost);
    this.scheduleReopen();
  }

  close() {
    this.closed = true;
    clearTimeout(this.retry);
    this.abort?.abort();
    this.abort = null;
    window.removeEventListener("offline", this.onOffline);
    window.removeEventListener("online", this.onOnline);
    this.setStatus(CONNECTION.closed);
  }
}
