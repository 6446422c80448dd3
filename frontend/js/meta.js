// @ts-check
// The paper's vocabulary from GET /api/v1/meta, and formatting of settings in physical units.
// Everything the server knows and the UI shows — settings, phases, ratings, scenarios,
// strategies, stop reasons, event kinds, timing, roles, protocols, devices and speed-ups,
// answers, job statuses, subject field limits, session kinds — comes from /meta
// (backend/gaitloop/api/meta_endpoints.py); the types below are what the UI reads of it.

import { api } from "./api.js";

/**
 * A robot setting (paper Table I) or a fixed one.
 * @typedef {object} SettingSpec
 * @property {string} key
 * @property {string} label
 * @property {string} unit  "deg", "km/h", "kg", "%", "cm" or "-"
 * @property {number} step  the device's increment
 * @property {number} lo
 * @property {number} hi
 * @property {number} decimals
 * @property {number} resolution  the finest value the device takes
 * @property {number} input_step  one press of a stepper
 * @property {string | null} symbol  "s1" … "s7" (null for fixed settings)
 * @property {number} [default]  fixed settings only
 */

/**
 * @typedef {object} Phase
 * @property {string} code  "HS", "MS", …
 * @property {string} label
 * @property {[number, number]} window  gait-index window in % of the stride
 */

/**
 * @typedef {object} Strategy
 * @property {string} name
 * @property {string} label
 * @property {boolean} live  a live trial may run it
 * @property {boolean} default
 * @property {boolean} reads_ratings  it waits for the walk's ratings
 */

/**
 * @typedef {object} Scenario  a Table VI test scenario
 * @property {number} number
 * @property {string} title
 * @property {string[]} observations
 * @property {{ setting: string, direction: number }[]} rule  the therapists' expected adaptation
 */

/** @typedef {{ code: string, headline: string, explanation: string }} StopReason */

/**
 * A trial's device; `speedups` are the speed-up choices (× real time) the UI offers, null when it
 * runs in real time only.
 * @typedef {{ name: string, label: string, speedups: number[] | null }} Device
 */

/**
 * A data-collection protocol ("table8", "multi_deviation").
 * @typedef {{ name: string, label: string, description: string, default: boolean }} Protocol
 */

/**
 * A job status; a final one never changes again.
 * @typedef {{ status: string, label: string, final: boolean }} JobStatus
 */

/**
 * The bounds of a number field (null: no bound); an exclusive bound is itself refused.
 * @typedef {{ min: number | null, min_exclusive: boolean, max: number | null,
 *   max_exclusive: boolean }} NumberLimits
 */

/**
 * The limits of a new subject's fields (the server's SubjectIn).
 * @typedef {object} SubjectFields
 * @property {NumberLimits} height_cm
 * @property {NumberLimits} weight_kg
 * @property {NumberLimits} age_years
 * @property {string[]} sex
 * @property {string} sex_default
 * @property {number} code_max_length
 */

/**
 * GET /meta.
 * @typedef {object} Meta
 * @property {SettingSpec[]} settings  the seven adapted settings, in the paper's order
 * @property {SettingSpec[]} fixed_settings
 * @property {Phase[]} phases  the rated gait phases, in order
 * @property {{ value: number, meaning: string }[]} ratings  the rating scale, lowest first
 * @property {{ name: string, label: string }[]} observations
 * @property {Scenario[]} scenarios
 * @property {Strategy[]} strategies
 * @property {StopReason[]} stop_reasons
 * @property {{ kind: string, meaning: string, persisted: boolean }[]} event_kinds  of a trial stream
 * @property {{ transient_s: number, rating_window_s: number, trial_measure_s: number,
 *   no_samples_s: number }} timing  seconds
 * @property {{ pattern: string, rule: string }} subject_code  the <input pattern> and the rule in words
 * @property {{ name: string, label: string }[]} roles  the user roles, in the server's order
 * @property {Protocol[]} protocols  the data-collection protocols, the default among them
 * @property {Device[]} devices
 * @property {{ min: number, max: number }} speedup  the speed-ups a trial accepts
 * @property {{ value: string, label: string }[]} answers  to a recommendation: agree, disagree, unsure
 * @property {JobStatus[]} job_statuses
 * @property {SubjectFields} subject_fields
 * @property {{ name: string, label: string }[]} session_kinds
 */

/** @type {Promise<Meta> | null} */
let cached = null;
/** @type {Meta | null} */
let loaded = null;

/** @returns {Promise<Meta>} */
export async function loadMeta() {
  if (!cached)
    cached = api.get("/meta").then(
      (/** @type {Meta} */ meta) => (loaded = meta),
      (err) => {
        cached = null;
        throw err;
      },
    );
  return cached;
}

/** GET /meta once it has arrived (the app loads it before any view), else null. */
export function loadedMeta() {
  return loaded;
}

/**
 * What the UI calls a role ("admin" → "Administrator"); the name if unknown.
 * @param {Meta | null} meta
 * @param {string} name
 */
export function roleLabel(meta, name) {
  return meta?.roles?.find((r) => r.name === name)?.label || name;
}

/**
 * A protocol by name (the default without one); an unknown one is shown by its name.
 * @param {Meta} meta
 * @param {string | null | undefined} [name]
 * @returns {Protocol}
 */
export function protocolOf(meta, name) {
  const all = meta.protocols || [];
  const found = name ? all.find((p) => p.name === name) : all.find((p) => p.default) || all[0];
  return found || { name: name || "", label: name || "", description: "", default: false };
}

/**
 * The speed-ups (× real time) the UI offers for the virtual device, real time first.
 * @param {Meta} meta
 * @returns {number[]}
 */
export function virtualSpeedups(meta) {
  return (meta.devices || []).find((d) => d.name === "virtual")?.speedups || [1];
}

/**
 * The words of a job status ("succeeded" → "Done"); the status if unknown.
 * @param {Meta | null} meta
 * @param {string} status
 */
export function jobStatusLabel(meta, status) {
  return meta?.job_statuses?.find((s) => s.status === status)?.label || status;
}

/**
 * Whether a job in this status never changes again (succeeded, failed, cancelled).
 * @param {Meta | null} meta
 * @param {string} status
 */
export function jobIsFinal(meta, status) {
  const known = meta?.job_statuses?.find((s) => s.status === status);
  return known ? known.final : status === "succeeded" || status === "failed";
}

/**
 * The words of an answer to a recommendation ("agree" → "Agree"); the value if unknown.
 * @param {Meta | null} meta
 * @param {string} value
 */
export function answerLabel(meta, value) {
  return meta?.answers?.find((a) => a.value === value)?.label || value;
}

/**
 * The <input type=number> bounds of a subject field: an exclusive bound moves one `step` inside.
 * @param {NumberLimits} limits
 * @param {number} step
 * @returns {{ min?: number, max?: number }}
 */
export function inputBounds(limits, step) {
  /** @type {{ min?: number, max?: number }} */
  const out = {};
  // round away float noise (100 + 0.1 → 100.1, not 100.10000000000001)
  const near = (/** @type {number} */ x) => Number(x.toFixed(6));
  if (limits.min !== null) out.min = limits.min_exclusive ? near(limits.min + step) : limits.min;
  if (limits.max !== null) out.max = limits.max_exclusive ? near(limits.max - step) : limits.max;
  return out;
}

/** @type {Record<string, string>} */
const UNIT_SUFFIX = { deg: "°", "km/h": " km/h", kg: " kg", "%": " %", cm: " cm", "-": "" };

/**
 * The strategies a live trial (or a model version) may run, the default first.
 * @param {Meta} meta
 */
export function liveStrategies(meta) {
  const live = (meta.strategies || []).filter((s) => s.live);
  return [...live.filter((s) => s.default), ...live.filter((s) => !s.default)];
}

/**
 * The words of a strategy name ("forward" → "forward sensitivity"); the name if unknown.
 * @param {Meta} meta
 * @param {string} name
 */
export function strategyLabel(meta, name) {
  return (meta.strategies || []).find((s) => s.name === name)?.label || name;
}

/**
 * {code, headline, explanation} of a stop reason; records from before reasons were stored
 * stopped because the model predicted no further improvement ("converged").
 * @param {Meta} meta
 * @param {string | null | undefined} code
 * @returns {StopReason}
 */
export function stopReason(meta, code) {
  const reasons = meta.stop_reasons || [];
  return (
    reasons.find((r) => r.code === (code || "converged")) || {
      code: code || "",
      headline: `Stop: ${code}`,
      explanation: "",
    }
  );
}

/**
 * The one-line meaning of a trial event kind, or "" when the server does not list it.
 * @param {Meta} meta
 * @param {string} kind
 */
export function eventMeaning(meta, kind) {
  return (meta.event_kinds || []).find((e) => e.kind === kind)?.meaning || "";
}

/**
 * The spec of an adapted or fixed setting.
 * @param {Meta} meta
 * @param {string} key
 * @returns {SettingSpec | undefined}
 */
export function specOf(meta, key) {
  return meta.settings.find((s) => s.key === key) || meta.fixed_settings.find((s) => s.key === key);
}

/**
 * "45°", "2.1 km/h", "0.55", "25 kg"; "–" for no value.
 * @param {SettingSpec | null | undefined} spec  without one: the number with 2 decimals
 * @param {unknown} value
 */
export function fmtValue(spec, value) {
  if (value === null || value === undefined || Number.isNaN(Number(value))) return "–";
  const digits = spec ? spec.decimals : 2;
  const text = Number(value).toFixed(digits).replace("-", "−");
  return text + (spec ? (UNIT_SUFFIX[spec.unit] ?? ` ${spec.unit}`) : "");
}

/**
 * A signed difference: "+6°", "−0.5 km/h".
 * @param {SettingSpec | null | undefined} spec
 * @param {number} delta
 */
export function fmtDelta(spec, delta) {
  const sign = delta > 0 ? "+" : delta < 0 ? "−" : "±";
  return sign + fmtValue(spec, Math.abs(delta));
}

/** @param {SettingSpec} spec */
export function fmtRange(spec) {
  return `${fmtValue(spec, spec.lo)} – ${fmtValue(spec, spec.hi)}`;
}

/**
 * The lowest and highest sum of one walk's ratings (every phase rated lowest, or highest): 4
 * and 12 for the paper's four phases rated 1–3.
 * @param {Meta} meta
 * @returns {[number, number]}
 */
export function ratingsSumRange(meta) {
  const values = meta.ratings.map((r) => r.value);
  return [meta.phases.length * Math.min(...values), meta.phases.length * Math.max(...values)];
}

/** @param {number} direction */
export function arrow(direction) {
  return direction > 0 ? "▲" : direction < 0 ? "▼" : "";
}

/** @param {string | null | undefined} iso */
export function fmtTime(iso) {
  if (!iso) return "–";
  const d = new Date(iso);
  return d.toLocaleString(undefined, { dateStyle: "medium", timeStyle: "short" });
}
