// @ts-check
// A live trial's state as the server sends it (GET /trials/{id}, the `state` event of its
// stream), and the few events the live view applies to it by itself.
//
// The server owns the state. The view takes it whole from the stream's `state` event — the
// first event of every connection, since the view's stream does not resume (events.js) — and
// between two of them applies only trivial updates: a field of the step an event names, the
// trial's end, and the next step appended after settings_applied. An event that does not fit
// (a step the trial does not have, a kind this code does not know) is not merged by hand: the
// view re-reads the state from the server (LiveStream.resync()).

/** @import { Bounds, Settings } from "./components/settings-editor.js" */

/**
 * A strategy's proposal for a step (docs/recommender.md); stop: true says why in `reason`.
 * @typedef {object} Recommendation
 * @property {boolean} [stop]
 * @property {string | null} [setting]  the setting to change
 * @property {number} [direction]  +1 or −1
 * @property {number} [from]
 * @property {number} [to]
 * @property {Settings} [current]
 * @property {Settings} [proposed]
 * @property {string | null} [reason]  a stop reason's code (GET /meta stop_reasons)
 * @property {number | null} [confidence]  the share of an ensemble that agrees
 * @property {boolean} [unsure]
 * @property {boolean} [with_ratings]  false: made without the walk's ratings
 * @property {string} [strategy]
 * @property {number | null} [model_version]
 * @property {Record<string, number>} [predicted_rewards]  phase code → predicted reward
 */

/**
 * One step of a trial: the walk at some settings, its recommendation, the answer, the change.
 * Every field but the index may be missing on a step the view appended itself.
 * @typedef {object} Step
 * @property {number} index
 * @property {boolean} [measured]
 * @property {Recommendation | null} [recommendation]
 * @property {boolean} [algorithm_stop]
 * @property {string | null} [response]  "agree", "disagree" or "unsure"
 * @property {string | null} [response_reason]
 * @property {string | null} [response_by]
 * @property {Settings | null} [applied_settings]
 * @property {{ source: string, changes: Record<string, { from: number, to: number }> } | null} [applied_change]
 * @property {number | null} [ratings_sum]
 * @property {boolean} [therapist_physiological]
 */

/**
 * @typedef {object} Trial
 * @property {number} id
 * @property {string} state  "running", or how it ended ("finished", "aborted")
 * @property {{ id: number, code: string, safety_bounds?: Bounds | null }} subject
 * @property {string} device  "virtual" or "external"
 * @property {number | null} scenario
 * @property {number} speedup
 * @property {string} strategy
 * @property {{ id: number, version: number } | null} model
 * @property {Settings} current_settings
 * @property {Settings} fixed_settings
 * @property {Step[]} steps  in order; the last one is the current step
 * @property {Record<string, any> | null} outcome  once the trial ended
 */

/** Kinds that change nothing the view keeps (they are told, or only the device acts on them). */
const NO_CHANGE = new Set(["trial_started", "device_settings", "measurement_failed", "recording_failed"]);

/**
 * The trial after one persisted event of its stream, or null when the event cannot be applied to
 * it (it names a step the trial does not have, or its kind is not known here): then re-read the
 * state from the server instead.
 * @param {Trial} trial
 * @param {string} kind
 * @param {any} d  the event's data (docs/api.md, "Live events")
 * @returns {Trial | null}
 */
export function applyEvent(trial, kind, d) {
  /**
   * The trial with `fields` set on step `index`; null when it has no such step.
   * @param {number} index
   * @param {Partial<Step>} fields
   */
  const onStep = (index, fields) => {
    const at = trial.steps.findIndex((s) => s.index === index);
    if (at < 0) return null;
    const steps = trial.steps.slice();
    steps[at] = { ...steps[at], ...fields };
    return { ...trial, steps };
  };
  switch (kind) {
    case "measured":
      return onStep(d.step, { measured: true });
    case "recommendation":
    case "stop":
      return onStep(d.step, { recommendation: d.recommendation, algorithm_stop: Boolean(d.recommendation?.stop) });
    case "response_logged":
      return onStep(d.step, { response: d.answer, response_reason: d.reason, response_by: d.by });
    case "ratings_logged":
      return onStep(d.step, { ratings_sum: d.sum });
    case "physiological":
      return onStep(d.step, { therapist_physiological: true });
    case "settings_applied": {
      const applied = onStep(d.step, {
        applied_settings: d.settings,
        applied_change: { source: d.source, changes: d.changes },
      });
      if (!applied) return null;
      if (applied.steps.some((s) => s.index === d.next_step)) return applied; // there already
      // the one append: the walk at the new settings becomes the current step, after the last one
      if (trial.steps[trial.steps.length - 1].index !== d.step) return null;
      return { ...applied, current_settings: d.settings, steps: [...applied.steps, { index: d.next_step }] };
    }
    case "trial_finished":
      return { ...trial, state: d.state, outcome: d.outcome };
    default:
      return NO_CHANGE.has(kind) ? trial : null;
  }
}
