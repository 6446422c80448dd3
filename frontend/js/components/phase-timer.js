// @ts-check
// The set timer of data collection (paper Appendix): a transient countdown (~15 s) until the
// walking is steady, then the rating window (~60 s); after it, the time over is shown.
// lock(reason) switches it off for good (a finished session has nothing to time).
//
// The timer is a function of two instants, not of the page: a run is {transientAt, ratingAt}
// (epoch ms; ratingAt is null until Skip transient, then the window starts transientAt +
// transient_s later). onRun(run) reports every change so the view can keep it, and resume(run)
// puts a kept run back (after a reload the countdown goes on instead of starting again).
//
// Cues (optional, off by default, remembered in localStorage): a beep made with the Web Audio
// API and a vibration (navigator.vibrate, where the device has it) when the rating window
// starts and when it ends. Only transitions seen live cue, not a resumed state.

import { h } from "../dom.js";

/** @import { Meta } from "../meta.js" */

/**
 * A timed set: when the walk started (transientAt) and when the rating window opened (ratingAt,
 * null until Skip transient), both epoch ms.
 * @typedef {{ transientAt: number, ratingAt: number | null }} TimerRun
 */

/** @typedef {"idle" | "transient" | "rating" | "over"} TimerPhase */

/** @type {Record<TimerPhase, string>} */
const LABEL = {
  idle: "Ready: set the robot to the target settings, then start the set.",
  transient: "Transient — wait for steady walking",
  rating: "Rating window — rate the four phases now",
  over: "Rating window over — save your ratings",
};

const CUES_KEY = "gaitloop.timerCues";

function storedCues() {
  try {
    return localStorage.getItem(CUES_KEY) === "on";
  } catch {
    return false;
  }
}

// one AudioContext for the page, made on first use (browsers let it sound after a user gesture)
/** @type {AudioContext | null} */
let audio = null;
/**
 * @param {number} freq  Hz
 * @param {number} seconds
 * @param {number} [delay]  seconds from now
 */
function beep(freq, seconds, delay = 0) {
  /** @type {typeof AudioContext | undefined} Safari before 14.1 names it webkitAudioContext */
  const Ctx = window.AudioContext || /** @type {any} */ (window).webkitAudioContext;
  if (!Ctx) return;
  try {
    audio ||= new Ctx();
    if (audio.state === "suspended") audio.resume().catch(() => {});
    const t = audio.currentTime + delay;
    const osc = audio.createOscillator();
    const gain = audio.createGain();
    osc.type = "sine";
    osc.frequency.value = freq;
    gain.gain.setValueAtTime(0.0001, t);
    gain.gain.exponentialRampToValueAtTime(0.35, t + 0.01);
    gain.gain.exponentialRampToValueAtTime(0.0001, t + seconds);
    osc.connect(gain).connect(audio.destination);
    osc.start(t);
    osc.stop(t + seconds + 0.02);
  } catch {
    // no sound on this device; the timer itself still shows the phase
  }
}

/**
 * Start of the window: one high beep and one buzz; end: two lower beeps and two buzzes.
 * @param {"start" | "end"} kind
 */
export function playCue(kind) {
  if (kind === "start") {
    beep(880, 0.18);
    navigator.vibrate?.(200);
  } else {
    beep(660, 0.15);
    beep(660, 0.15, 0.25);
    navigator.vibrate?.([150, 100, 150]);
  }
}

/**
 * @param {Meta["timing"]} timing  from GET /meta
 * @param {object} [handlers]
 * @param {(phase: TimerPhase) => void} [handlers.onPhase]  on every change of phase
 * @param {(run: TimerRun | null) => void} [handlers.onRun]  when a run starts, skips or is dropped
 */
export function phaseTimer(timing, { onPhase = () => {}, onRun = () => {} } = {}) {
  const num = h("span.big-num", { role: "timer", "aria-label": "Seconds left", "data-testid": "timer-seconds" }, "–");
  const label = h("span.timer-phase", { "aria-live": "polite", "data-testid": "timer-phase" }, LABEL.idle);
  const bar = h("div");
  const progress = h(
    "div.progress",
    {
      role: "progressbar",
      "aria-label": "Time in this phase",
      "aria-valuemin": 0,
      "aria-valuemax": 100,
      "aria-valuenow": 0,
    },
    bar,
  );
  // A click with the pointer (detail > 0) hands the keyboard back to the page: the pad keys,
  // Enter (save) and Space then work as documented instead of pressing this button again
  // ("Restart set" would throw the rating window away). Keyboard activation keeps the focus.
  const startBtn = h(
    "button.primary.big",
    {
      type: "button",
      onclick: (e) => {
        advance();
        if (e.detail > 0) startBtn.blur();
      },
    },
    `Start set (${timing.transient_s} s transient)`,
  );
  const el = h("div.timer-box", h("div.timer", num, h("div.timer-mid", label, progress), startBtn));

  let cues = storedCues();
  const cueBox = h("input", {
    type: "checkbox",
    id: "timer-cues",
    checked: cues,
    "aria-describedby": "timer-cues-note",
    onchange: () => {
      cues = cueBox.checked;
      try {
        localStorage.setItem(CUES_KEY, cues ? "on" : "off");
      } catch {
        /* not kept: private mode */
      }
      if (cues) beep(880, 0.08); // the tick is the user's gesture that lets the page sound later
      // ticked with the pointer: the keys go back to the pads (a focused box takes Space itself)
      if (!cueBox.matches(":focus-visible")) cueBox.blur();
    },
  });
  /** The "Cues" toggle, for the view to place near the timer. */
  const cueToggle = h(
    "div.cue-toggle",
    h("label.row", { for: "timer-cues" }, cueBox, "Cues"),
    h(
      "span.sr-only",
      { id: "timer-cues-note" },
      "A beep and a vibration when the rating window starts and when it ends",
    ),
  );

  /** @type {TimerPhase} */
  let phase = "idle";
  let began = 0;
  let endsAt = 0;
  /** @type {TimerRun | null} */
  let run = null;
  /** @type {number | undefined} */
  let tick;
  let lockedBecause = "";

  /**
   * Where a run stands at `now`: the phase and the instants it began and ends.
   * @param {number} now
   * @returns {{ p: TimerPhase, from: number, to: number }}
   */
  function derive(now) {
    if (!run) return { p: "idle", from: 0, to: 0 };
    const ratingAt = run.ratingAt ?? run.transientAt + timing.transient_s * 1000;
    if (now < ratingAt) return { p: "transient", from: run.transientAt, to: ratingAt };
    const end = ratingAt + timing.rating_window_s * 1000;
    if (now < end) return { p: "rating", from: ratingAt, to: end };
    return { p: "over", from: end, to: end };
  }

  /**
   * @param {TimerPhase} p
   * @param {boolean} live  a transition seen as it happens (cues sound), not a resumed state
   */
  function enter(p, live) {
    const was = phase;
    phase = p;
    el.className = `timer-box timer-${p}`;
    label.textContent = lockedBecause || LABEL[p];
    startBtn.textContent = {
      idle: `Start set (${timing.transient_s} s transient)`,
      transient: "Skip transient",
      rating: "Restart set",
      over: "Restart set",
    }[p];
    startBtn.disabled = Boolean(lockedBecause);
    startBtn.title = lockedBecause;
    if (live && cues && was !== p) {
      if (p === "rating") playCue("start");
      else if (p === "over" && was === "rating") playCue("end");
    }
    onPhase(p);
  }

  function paint(live = true) {
    const now = Date.now();
    const d = derive(now);
    began = d.from;
    endsAt = d.to;
    if (d.p !== phase) enter(d.p, live);
    if (phase === "idle") {
      num.textContent = "–";
      bar.style.width = "0";
      progress.setAttribute("aria-valuenow", "0");
      return;
    }
    if (phase === "over") {
      num.textContent = `+${Math.floor((now - began) / 1000)} s`;
      bar.style.width = "100%";
      progress.setAttribute("aria-valuenow", "100");
      return;
    }
    num.textContent = `${Math.ceil((endsAt - now) / 1000)} s`;
    const frac = Math.min(1, (now - began) / (endsAt - began));
    bar.style.width = `${Math.round(frac * 100)}%`;
    progress.setAttribute("aria-valuenow", String(Math.round(frac * 100)));
  }

  function ticking() {
    clearInterval(tick);
    tick = setInterval(() => paint(true), 250);
  }

  function advance() {
    if (lockedBecause) return;
    const now = Date.now();
    if (phase === "transient" && run) run = { ...run, ratingAt: now };
    else run = { transientAt: now, ratingAt: null };
    onRun({ ...run });
    ticking();
    paint(true);
  }

  function stop() {
    clearInterval(tick);
    tick = undefined;
  }

  el.classList.add("timer-idle");
  return {
    el,
    cueToggle,
    advance,
    get phase() {
      return phase;
    },
    get cues() {
      return cues;
    },
    /** Back to idle; the run is dropped (onRun(null)). */
    reset() {
      stop();
      const had = run !== null;
      run = null;
      paint(false);
      if (had) onRun(null);
    },
    /** Stop ticking and keep the run (the view goes away; the set goes on). */
    stop,
    /**
     * Put a kept run back: the phase and the seconds left follow from its instants.
     * @param {{ transientAt: number, ratingAt?: number | null } | null | undefined} kept
     */
    resume(kept) {
      if (lockedBecause || !kept || !Number.isFinite(kept.transientAt)) return;
      const ratingAt = kept.ratingAt ?? NaN;
      run = { transientAt: kept.transientAt, ratingAt: Number.isFinite(ratingAt) ? ratingAt : null };
      paint(false);
      ticking();
    },
    /**
     * Switch the timer off: Start set disabled, `reason` shown in place of the phase.
     * @param {string} reason
     */
    lock(reason) {
      lockedBecause = reason;
      this.reset();
      enter("idle", false);
    },
  };
}
