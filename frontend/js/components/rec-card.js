// @ts-check
// The pushed recommendation: "Knee ROM 45° → 48° ▲ increase" (or "Stop: all four phases rated
// 3"), predicted rewards per phase, ✓ / ✗ / ? with an optional reason, apply, apply a different
// change, and the therapist's "physiological gait reached". A proposal the strategy's ensemble
// does not back is shown as a question ("Try …?"), not as a confident step. While a strategy
// that reads the walk's ratings waits for them, the card says so and offers to ask without.

import { clear, h } from "../dom.js";
import { answerLabel, arrow, fmtValue, specOf, stopReason } from "../meta.js";
import { settingsEditor } from "./settings-editor.js";
import { answerMark } from "./timeline.js";

/** @import { Meta } from "../meta.js" */
/** @import { Recommendation, Step, Trial } from "../trial.js" */

/**
 * An answer on its way to the server, by step index (the view keeps them).
 * @typedef {Record<number, { answer: string, clientId: string, retrying: boolean }>} PendingAnswers
 */

/**
 * What the card's controls do; each gets the step's index.
 * @typedef {object} RecCardHandlers
 * @property {(index: number, answer: string, reason: string) => void} onAnswer
 * @property {(index: number) => void} onApply
 * @property {(index: number, settings: Record<string, number>) => void} onApplyOther
 * @property {() => void} onPhysiological
 * @property {(index: number) => void} [onRecommendUnrated]
 */

/**
 * How sure the strategy is (Recommendation.confidence / .unsure; only strategies with an
 * ensemble, e.g. `forward`, send them): the share of ensemble members that chose the same.
 * @param {Recommendation} rec
 */
function confidenceLine(rec) {
  if (rec.confidence === null || rec.confidence === undefined) return null;
  const pct = `${Math.round(Number(rec.confidence) * 100)} %`;
  const doubt = rec.stop
    ? `Unsure: only ${pct} of the ensemble agree to stop. Judge it yourself.`
    : `A question, not a step: only ${pct} of the ensemble agree. ` +
      "Judge it yourself — apply it, answer ?, or apply a different change.";
  return rec.unsure
    ? h(
        "p.rec-confidence.rec-unsure",
        { "data-testid": "rec-confidence", dataset: { unsure: "true" } },
        h("span", { "aria-hidden": "true" }, "? "),
        doubt,
      )
    : h(
        "p.rec-confidence",
        { "data-testid": "rec-confidence", dataset: { unsure: "false" } },
        `${pct} of the ensemble agree`,
      );
}

/**
 * Whether the recommendation saw the current walk's ratings (strategies that read them).
 * @param {Recommendation} rec
 */
function ratingsLine(rec) {
  if (rec.with_ratings !== false) return null;
  return h(
    "p.small.rec-unrated",
    { "data-testid": "rec-unrated" },
    "Made without this walk's ratings (asked by the clinician).",
  );
}

/**
 * @param {Meta} meta
 * @param {RecCardHandlers} handlers
 */
export function recCard(meta, handlers) {
  const title = h("h2", { id: "rec-title" }, "Recommendation");
  const body = h("div.rec-body", { "aria-live": "polite", "data-testid": "rec-body" });
  // the server's answers (GET /meta), each with its symbol and colour
  const answerButtons = meta.answers.map(({ value: answer, label }) =>
    h(
      `button.answer.answer-${answer}`,
      {
        type: "button",
        "aria-pressed": "false",
        dataset: { answer },
        "aria-label": `${label} ${answerMark(answer).about} the recommendation`,
        onclick: () => handlers.onAnswer(current.index, answer, reason.value.trim()),
      },
      h("span.sym", { "aria-hidden": "true" }, answerMark(answer).sym),
      label.toLowerCase(),
    ),
  );
  const answerNote = h("p.small", { "data-testid": "answer-note", "aria-live": "polite" });
  const reason = h("input.reason", {
    id: "reason",
    type: "text",
    maxlength: 2000,
    placeholder: "Reason (optional)",
    "aria-label": "Reason for your answer (optional)",
  });
  const applyBtn = h(
    "button.primary.big",
    { type: "button", id: "apply-rec", onclick: () => handlers.onApply(current.index) },
    "Apply",
  );
  const otherBtn = h(
    "button.big",
    { type: "button", "aria-expanded": "false", "aria-controls": "other-change", onclick: () => toggleOther() },
    "Apply a different change…",
  );
  const physBtn = h(
    "button.big",
    { type: "button", onclick: () => handlers.onPhysiological() },
    h("span", { "aria-hidden": "true" }, "■"),
    "Physiological gait reached",
  );
  const other = h("div.other-change", { id: "other-change", hidden: true });
  const answers = h("div.answers", { role: "group", "aria-label": "Your answer to the recommendation" }, answerButtons);
  const controls = h(
    "div.rec-controls",
    answers,
    reason,
    answerNote,
    h("div.rec-actions", applyBtn, otherBtn, physBtn),
    other,
  );
  const el = h("section.card.rec-card", { "aria-labelledby": "rec-title" }, title, body, controls);
  /** @type {Step} */
  let current = { index: -1 };
  let unratedArmed = false;
  /** @type {Trial | null} */
  let trialRef = null;

  function toggleOther(open = other.hidden) {
    other.hidden = !open;
    otherBtn.setAttribute("aria-expanded", String(open));
    if (!open || !trialRef) return;
    const go = h("button.primary", { type: "button", disabled: true }, "Apply these settings");
    const editor = settingsEditor(meta, trialRef.current_settings, {
      bounds: trialRef.subject?.safety_bounds,
      idPrefix: "other",
      onChange: (c) => {
        go.disabled = !Object.keys(c).length;
      },
    });
    go.addEventListener("click", () => handlers.onApplyOther(current.index, editor.changed()));
    other.replaceChildren(
      h("h3", "A different change"),
      h("p.small.muted", "Change one or more settings by device steps; only changed settings are sent."),
      editor.el,
      h("div.row", go, h("button", { type: "button", onclick: () => toggleOther(false) }, "Cancel")),
    );
  }

  /**
   * Show the trial's current (last) step.
   * @param {Trial} trial
   * @param {PendingAnswers | null} [pending]
   * @param {number | null} [silentS]  seconds since the last sample arrived while this step is
   *   being measured (null while samples flow), so an adapter that sends nothing does not look
   *   like a measurement in progress
   */
  function update(trial, pending, silentS = null) {
    trialRef = trial;
    /** @type {Step} */
    const step = trial.steps[trial.steps.length - 1] || { index: 0 };
    if (step.index !== current.index) {
      reason.value = "";
      toggleOther(false);
    }
    current = step;
    const rec = step.recommendation;
    const finished = trial.state !== "running";
    title.textContent = `Recommendation (step ${step.index})`;
    const p = pending?.[step.index];
    const shown = p?.answer || step.response;
    for (const b of answerButtons) {
      b.setAttribute("aria-pressed", String(shown === b.dataset.answer));
      b.dataset.pending = String(Boolean(p && p.answer === b.dataset.answer));
      b.disabled = !rec;
    }
    reason.disabled = !rec;
    answerNote.textContent = p
      ? p.retrying
        ? `Not sent yet: your ${answerLabel(meta, p.answer).toLowerCase()} is kept and sent ` +
          "when the connection is back."
        : "Sending…"
      : step.response
        ? `Logged: ${answerMark(step.response).sym} ${answerLabel(meta, step.response).toLowerCase()}` +
          (step.response_by ? ` by ${step.response_by}` : "") +
          (step.response_reason ? ` — “${step.response_reason}”` : "")
        : "";
    controls.hidden = finished;
    physBtn.disabled = finished;
    physBtn.setAttribute("aria-pressed", String(Boolean(step.therapist_physiological)));
    otherBtn.disabled = finished || (step.applied_settings !== null && step.applied_settings !== undefined);
    if (finished) {
      const o = trial.outcome || {};
      title.textContent = `Trial ${trial.state}`;
      const n = o.adaptations ?? 0;
      body.replaceChildren(
        h("p.rec-done", `■ ${n} adaptation${n === 1 ? "" : "s"}`),
        h(
          "p",
          `Therapist: physiological at step ${o.therapist_physiological_step ?? "–"} · ` +
            `algorithm stop at step ${o.algorithm_stop_step ?? "–"}`,
        ),
      );
      return;
    }
    if (!rec && step.measured) {
      applyBtn.disabled = true;
      applyBtn.textContent = "Apply";
      const ask = h(
        "button",
        {
          type: "button",
          "data-testid": "recommend-unrated",
          onclick: () => {
            if (!unratedArmed) {
              // a second click confirms: everybody on the trial then gets it
              unratedArmed = true;
              ask.textContent = "Confirm: recommend without the ratings";
              setTimeout(() => {
                unratedArmed = false;
                ask.textContent = "Recommend without ratings…";
              }, 5000);
              return;
            }
            unratedArmed = false;
            ask.disabled = true;
            handlers.onRecommendUnrated?.(step.index);
          },
        },
        "Recommend without ratings…",
      );
      body.replaceChildren(
        h(
          "div.measuring",
          { "data-testid": "awaiting-ratings" },
          h("span.dot", { "aria-hidden": "true" }),
          h(
            "div",
            h("strong", "Measured. Waiting for this walk's ratings…"),
            h(
              "p.small.muted",
              `The ${trial.strategy} strategy uses the therapist's ratings of the walk it recommends for, ` +
                `as it was tested. The recommendation appears as soon as the ${meta.phases.length} phases are rated.`,
            ),
            h("p.small.muted", "No therapist rating? Ask without the ratings; the recommendation then says so."),
            ask,
          ),
        ),
      );
      return;
    }
    if (!rec) {
      applyBtn.disabled = true;
      applyBtn.textContent = "Apply";
      const t = meta.timing;
      const factor = trial.speedup && trial.speedup !== 1 ? ` (device time; ${trial.speedup}× faster here)` : "";
      if (silentS !== null) {
        body.replaceChildren(
          h(
            "div.measuring.no-samples",
            { "data-testid": "no-samples", role: "status" },
            h(
              "div",
              h("strong", `No samples arriving — nothing for ${Math.round(silentS)} s`),
              h(
                "p.small.muted",
                trial.device === "virtual"
                  ? "The virtual device has stopped sending. Reload the page; if it stays silent, " +
                      "finish this trial and start a new one."
                  : "The robot adapter sends nothing to this trial. Check that the adapter runs, is connected " +
                      "and streams to this trial; the measurement starts with its first samples.",
              ),
            ),
          ),
        );
        return;
      }
      body.replaceChildren(
        h(
          "div.measuring",
          { "data-testid": "measuring" },
          h("span.dot", { "aria-hidden": "true" }),
          h(
            "div",
            h("strong", "Measuring the gait at the current settings…"),
            h(
              "p.small.muted",
              `${t.transient_s} s to steady walking, then ${t.trial_measure_s} s of measurement${factor}. ` +
                "The recommendation appears here by itself.",
            ),
          ),
        ),
      );
      return;
    }
    const rewards = h(
      "div.rewards",
      { role: "group", "aria-label": "Predicted reward by phase" },
      meta.phases.map((ph) =>
        h(
          "span.reward",
          `${ph.code} ${Number(rec.predicted_rewards?.[ph.code] ?? NaN)
            .toFixed(2)
            .replace("-", "−")}`,
        ),
      ),
    );
    if (rec.stop || !rec.setting) {
      applyBtn.disabled = true;
      applyBtn.textContent = "Nothing to apply";
      const why = stopReason(meta, rec.reason);
      clear(
        body,
        h("p.rec-stop", { "data-testid": "rec-text", dataset: { reason: why.code } }, why.headline),
        h("p.muted", `${why.explanation} Confirm with ✓, or apply a different change.`),
        confidenceLine(rec),
        ratingsLine(rec),
        rewards,
        h("p.small.muted", `${rec.strategy} · model v${rec.model_version ?? "?"}`),
      );
      return;
    }
    const spec = specOf(meta, rec.setting);
    const label = spec?.label ?? rec.setting; // a setting /meta does not list: its key
    const from = rec.from ?? rec.current?.[rec.setting];
    const to = rec.to ?? rec.proposed?.[rec.setting];
    const up = (rec.direction ?? 0) > 0;
    // the forward strategy may move 1–2 grid steps at once (BWS 2–3), docs/recommender.md
    const steps = spec?.step ? Math.max(1, Math.round(Math.abs(Number(to) - Number(from)) / spec.step)) : 1;
    const applied = step.applied_settings !== null && step.applied_settings !== undefined;
    applyBtn.disabled = applied;
    applyBtn.textContent = applied ? "Applied" : `Apply ${label} ${fmtValue(spec, to)}`;
    // clear() skips the null confidence line of strategies without an ensemble (the DOM's own
    // replaceChildren would print "null")
    const text = `${label} ${fmtValue(spec, from)} → ${fmtValue(spec, to)}`;
    clear(
      body,
      h(
        "p.rec-main",
        { "data-testid": "rec-text", dataset: { question: String(Boolean(rec.unsure)) } },
        rec.unsure ? `Try ${text}?` : text,
      ),
      h(
        "p.rec-dir",
        `${arrow(rec.direction ?? 0)} ${up ? "increase" : "decrease"} ` +
          `by ${steps === 1 ? "one step" : `${steps} steps`} (${spec?.symbol ?? rec.setting}${up ? "↑" : "↓"})`,
      ),
      confidenceLine(rec),
      ratingsLine(rec),
      rewards,
      h("p.small.muted", `${rec.strategy} · model v${rec.model_version ?? "?"}`),
    );
  }
  return { el, update };
}
