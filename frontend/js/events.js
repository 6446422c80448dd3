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

import { api } from "./api.js";

export const CONNECTION = { connecting: "connecting", live: "live", lost: "lost", closed: "closed" };

/** Reconnect delays (ms): the first retry, the cap, and the shortest wait when the server asks. */
export const BACKOFF = { baseMs: 1000, capMs: 30000, minMs: 250 };

/**
 * The wait before reconnect attempt `failures` (1, 2, …): Retry-After (seconds) when the server
 * sent one, plus up to a second of jitter; else "full jitter" over an exponentially growing
 * window, min(cap, base · 2^(failures−1)).
 */
export function reconnectDelay(failures, retryAfter = null, random = Math.random) {
  const seconds = Number.parseFloat(retryAfter);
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
   * @param {(status: string) => void} onStatus
   */
  constructor(path, kinds, onEvent, onStatus = () => {}) {
    Object.assign(this, { path, kinds: new Set(kinds), onEvent, onStatus });
    this.lastId = null;
    this.abort = null;
    this.status = null;
    this.retry = null;
    this.failures = 0;
    this.closed = false;
    this.onOffline = () => this.lose();
    this.onOnline = () => this.open();
    window.addEventListener("offline", this.onOffline);
    window.addEventListener("online", this.onOnline);
    this.open();
  }

  setStatus(status) {
    if (status === this.status) return;
    this.status = status;
    this.onStatus(status);
  }

  /** Connect now (closing the current connection, if any). */
  open() {
    if (this.closed) return;
    clearTimeout(this.retry);
    this.abort?.abort();
    const abort = new AbortController();
    this.abort = abort;
    this.setStatus(this.lastId === null ? CONNECTION.connecting : CONNECTION.lost);
    this.run(abort).then(
      (retryAfter) => this.ended(abort, retryAfter),
      () => this.ended(abort, null),
    );
  }

  /** One connection: resolves when it ends, with the server's Retry-After if it refused. */
  async run(abort) {
    const headers = { Accept: "text/event-stream" };
    if (this.lastId !== null) headers["Last-Event-ID"] = this.lastId;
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
    this.setStatus(CONNECTION.live);
    await this.read(res.body, abort);
    return null;
  }

  /** Parse the event stream (https://html.spec.whatwg.org/#event-stream-interpretation). */
  async read(body, abort) {
    const reader = body.pipeThrough(new TextDecoderStream()).getReader();
    let buffer = "";
    let kind = "";
    let data = [];
    let id = null;
    for (;;) {
      const { value, done } = await reader.read();
      if (done || abort.signal.aborted) return;
      buffer += value;
      const lines = buffer.split("\n"); // the server ends lines with CRLF
      buffer = lines.pop(); // an incomplete last line waits for more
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

  dispatch(kind, text, abort) {
    if (abort !== this.abort) return;
    let data = null;
    try {
      data = JSON.parse(text);
    } catch {
      return;
    }
    this.onEvent(kind, data, this.lastId ?? "");
  }

  /** A connection ended (refused, failed or dropped): reconnect later, unless replaced or closed. */
  ended(abort, retryAfter) {
    if (abort !== this.abort || this.closed) return;
    this.abort = null;
    this.setStatus(CONNECTION.lost);
    this.scheduleReopen(retryAfter);
  }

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
