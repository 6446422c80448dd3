// @ts-check
// The paper's vocabulary from GET /api/v1/meta, and formatting of settings in physical units.
// Everything the server knows and the UI shows — settings, phases, ratings, scenarios,
// strategies, stop reasons, event kinds, timing — comes from /meta (api/routes/meta.py); the
// types below are what the UI reads of it.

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
 */

/** @type {Promise<Meta> | null} */
let cached = null;

/** @returns {Promise<Meta>} */
export async function loadMeta() {
  if (!cached)
    cached = api.get("/meta").catch((err) => {
      cached = null;
      throw err;
    });
  return cached;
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
