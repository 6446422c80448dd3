// The set timer of data collection (paper Appendix): a transient countdown (~15 s) until the
// walking is steady, then the rating window (~60 s); after it, the time over is shown.
// lock(reason) switches it off for good (a finished session has nothing to time).

import { h } from "../dom.js";

const LABEL = {
  idle: "Ready: set the robot to the target settings, then start the set.",
  transient: "Transient — wait for steady walking",
  rating: "Rating window — rate the four phases now",
  over: "Rating window over — save your ratings",
};

export function phaseTimer(timing, { onPhase = () => {} } = {}) {
  const num = h("span.big-num", { role: "timer", "aria-label": "Seconds left", "data-testid": "timer-seconds" }, "–");
  const label = h("span.timer-phase", { "aria-live": "polite", "data-testid": "timer-phase" }, LABEL.idle);
  const bar = h("div");
  const progress = h("div.progress", { role: "progressbar", "aria-label": "Time in this phase", "aria-valuemin": 0, "aria-valuemax": 100, "aria-valuenow": 0 }, bar);
  // A click with the pointer (detail > 0) hands the keyboard back to the page: the pad keys,
  // Enter (save) and Space then work as documented instead of pressing this button again
  // ("Restart set" would throw the rating window away). Keyboard activation keeps the focus.
  const startBtn = h("button.primary.big", { type: "button", onclick: (e) => { advance(); if (e.detail > 0) startBtn.blur(); } }, `Start set (${timing.transient_s} s transient)`);
  const el = h("div.timer-box", h("div.timer", num, h("div.timer-mid", label, progress), startBtn));
  let phase = "idle";
  let endsAt = 0;
  let began = 0;
  let tick = null;
  let lockedBecause = "";

  function set(p, seconds) {
    phase = p;
    began = Date.now();
    endsAt = began + seconds * 1000;
    el.className = `timer-box timer-${p}`;
    label.textContent = lockedBecause || LABEL[p];
    startBtn.textContent = { idle: `Start set (${timing.transient_s} s transient)`, transient: "Skip transient", rating: "Restart set", over: "Restart set" }[p];
    startBtn.disabled = Boolean(lockedBecause);
    startBtn.title = lockedBecause;
    onPhase(p);
    paint();
  }
  function paint() {
    const now = Date.now();
    if (phase === "idle") {
      num.textContent = "–";
      bar.style.width = "0";
      progress.setAttribute("aria-valuenow", "0");
      return;
    }
    const left = Math.ceil((endsAt - now) / 1000);
    if (left <= 0 && phase === "transient") return set("rating", timing.rating_window_s);
    if (left <= 0 && phase === "rating") set("over", 0);
    if (phase === "over") {
      num.textContent = `+${Math.floor((now - began) / 1000)} s`;
      bar.style.width = "100%";
      return;
    }
    num.textContent = `${left} s`;
    const frac = Math.min(1, (now - began) / (endsAt - began));
    bar.style.width = `${Math.round(frac * 100)}%`;
    progress.setAttribute("aria-valuenow", String(Math.round(frac * 100)));
  }
  function advance() {
    if (lockedBecause) return;
    clearInterval(tick);
    tick = setInterval(paint, 250);
    if (phase === "transient") set("rating", timing.rating_window_s);
    else set("transient", timing.transient_s);
  }
  return {
    el,
    advance,
    get phase() { return phase; },
    reset() {
      clearInterval(tick);
      tick = null;
      set("idle", 0);
    },
    /** Switch the timer off: Start set disabled, `reason` shown in place of the phase. */
    lock(reason) {
      lockedBecause = reason;
      this.reset();
    },
  };
}
