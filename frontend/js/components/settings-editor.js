// @ts-check
// Steppers for the seven adapted settings: one press moves a setting by its `input_step` (Table I's
// increment; 1 kg for the continuous body-weight support, which can also be typed to its 0.1-kg
// resolution), inside the device range (or the subject's narrower safety bounds). Used for
// initial settings, the IPG and "apply a different change".

import { h } from "../dom.js";
import { fmtValue, fmtRange } from "../meta.js";

/** @import { Meta, SettingSpec } from "../meta.js" */

/** @typedef {Record<string, number>} Settings  setting key → value */

/**
 * A subject's safety bounds: setting key → [lo, hi] (or {lo, hi}); missing keys: the device range.
 * @typedef {Record<string, any>} Bounds
 */

/**
 * @param {Meta} meta  GET /meta
 * @param {Record<string, number | null | undefined> | null} [base]  starting values (missing
 *   keys start at the middle of the range)
 * @param {object} [options]
 * @param {Bounds | null} [options.bounds]  the subject's safety bounds
 * @param {string} [options.idPrefix]  for element ids
 * @param {(changed: Settings) => void} [options.onChange]  after every change, with the changed settings
 */
export function settingsEditor(meta, base = {}, { bounds = {}, idPrefix = "set", onChange = () => {} } = {}) {
  /** @type {Settings} */
  const start = {};
  /** @type {Settings} */
  const now = {};
  /**
   * @type {Record<string, { row: HTMLElement, out: HTMLInputElement | HTMLOutputElement,
   *   minus: HTMLButtonElement, plus: HTMLButtonElement }>}
   */
  const rows = {};
  /**
   * @param {SettingSpec} spec
   * @returns {[number, number]}
   */
  const limits = (spec) => {
    const b = bounds?.[spec.key];
    const lo = b ? Math.max(spec.lo, Number(b[0] ?? b.lo)) : spec.lo;
    const hi = b ? Math.min(spec.hi, Number(b[1] ?? b.hi)) : spec.hi;
    return [lo, hi];
  };
  /**
   * The device value nearest to `v` inside the limits.
   * @param {SettingSpec} spec
   * @param {number} v
   */
  const snap = (spec, v) => {
    const [lo, hi] = limits(spec);
    const k = Math.round((v - spec.lo) / spec.resolution);
    const s = Number((spec.lo + k * spec.resolution).toFixed(spec.decimals + 2));
    return Math.min(hi, Math.max(lo, s));
  };
  /** @param {SettingSpec} spec */
  const typed = (spec) => spec.resolution < spec.step;
  const el = h("div.settings-editor");
  for (const spec of meta.settings) {
    const [lo, hi] = limits(spec);
    const out = typed(spec)
      ? h("input", {
          id: `${idPrefix}-${spec.key}`,
          type: "number",
          inputmode: "decimal",
          step: String(spec.resolution),
          min: String(lo),
          max: String(hi),
          "aria-label": `${spec.label} (${spec.unit})`,
          onchange: (/** @type {Event} */ ev) => enter(spec, /** @type {HTMLInputElement} */ (ev.target)),
        })
      : h("output", { id: `${idPrefix}-${spec.key}`, "aria-live": "off" });
    const by = fmtValue(spec, spec.input_step);
    const minus = h(
      "button",
      { type: "button", "aria-label": `Decrease ${spec.label} by ${by}`, onclick: () => bump(spec, -1) },
      "−",
    );
    const plus = h(
      "button",
      { type: "button", "aria-label": `Increase ${spec.label} by ${by}`, onclick: () => bump(spec, 1) },
      "+",
    );
    const note = typed(spec)
      ? `${fmtRange({ ...spec, lo, hi })} · type it or step ${by}`
      : `${fmtRange({ ...spec, lo, hi })} · step ${by}`;
    const row = h(
      "div.stepper",
      { role: "group", "aria-label": spec.label, dataset: { key: spec.key } },
      h("span", h("strong", spec.label), h("br"), h("span.small.muted", note)),
      minus,
      out,
      plus,
    );
    rows[spec.key] = { row, out, minus, plus };
    el.append(row);
  }
  function paint() {
    for (const spec of meta.settings) {
      const r = rows[spec.key];
      const [lo, hi] = limits(spec);
      if (typed(spec)) r.out.value = String(now[spec.key]);
      else r.out.textContent = fmtValue(spec, now[spec.key]);
      r.minus.disabled = now[spec.key] <= lo + 1e-9;
      r.plus.disabled = now[spec.key] >= hi - 1e-9;
      r.row.classList.toggle("changed", Math.abs(now[spec.key] - start[spec.key]) > 1e-9);
    }
  }
  /**
   * @param {SettingSpec} spec
   * @param {number} dir  +1 or −1
   */
  function bump(spec, dir) {
    now[spec.key] = snap(spec, now[spec.key] + dir * spec.input_step);
    paint();
    onChange(api.changed());
  }
  // A typed value goes to the nearest device value inside the limits; the field shows where it went.
  /**
   * @param {SettingSpec} spec
   * @param {HTMLInputElement} input
   */
  function enter(spec, input) {
    const v = Number(String(input.value).replace(",", "."));
    if (input.value !== "" && Number.isFinite(v)) now[spec.key] = snap(spec, v);
    paint();
    onChange(api.changed());
  }
  const api = {
    el,
    /** @param {Record<string, number | null | undefined> | null | undefined} values  start over from these */
    set(values) {
      for (const spec of meta.settings) {
        const v = values?.[spec.key];
        start[spec.key] = snap(spec, v === undefined || v === null ? (spec.lo + spec.hi) / 2 : Number(v));
        now[spec.key] = start[spec.key];
      }
      paint();
    },
    /** @returns {Settings} every setting */
    values: () => ({ ...now }),
    /** @returns {Settings} the settings that differ from the start */
    changed: () =>
      Object.fromEntries(
        meta.settings.filter((s) => Math.abs(now[s.key] - start[s.key]) > 1e-9).map((s) => [s.key, now[s.key]]),
      ),
  };
  api.set(base);
  return api;
}
