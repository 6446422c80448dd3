// @ts-check
// The rating pads: one row per rated gait phase, one pad per rating, with the ratings' meanings
// (paper §IV-B) — phases and ratings as GET /meta lists them (HS, MS, TO, MSW × 1/2/3).
//
// Keyboard: the keys mirror the pads' grid, one keyboard row per phase in order — HS 1 2 3,
// MS Q W E, TO A S D, MSW Z X C.

import { h, typingIn } from "../dom.js";

/** @import { Meta } from "../meta.js" */

/** @typedef {Record<string, number | undefined>} PadValues  phase code → rating */

/** One keyboard row per phase, one key per rating (phases or ratings beyond it get no key). */
const KEY_ROWS = ["123", "qwe", "asd", "zxc"];

/**
 * The shortcut keys: phase code → one key per rating, in /meta's order.
 * @param {Meta} meta
 * @returns {Record<string, string[]>}
 */
export function padKeys(meta) {
  return Object.fromEntries(
    meta.phases.map((p, i) => [p.code, [...(KEY_ROWS[i] || "")].slice(0, meta.ratings.length)]),
  );
}

/**
 * @param {Meta} meta  GET /meta (phases, ratings)
 * @param {object} [options]
 * @param {(values: PadValues) => void} [options.onChange]  called after every change
 * @param {string} [options.idPrefix]  prefix for element ids
 * @param {boolean} [options.compact]  hide the meanings under the numbers
 */
export function ratingPads(meta, { onChange = () => {}, idPrefix = "pad", compact = false } = {}) {
  /** @type {PadValues} */
  const values = {};
  /** @type {Record<string, HTMLButtonElement[]>} */
  const buttons = {};
  const keys = padKeys(meta);
  const rows = meta.phases.map((p) => {
    buttons[p.code] = meta.ratings.map((r, i) =>
      h(
        "button.pad",
        {
          type: "button",
          role: "radio",
          "aria-checked": "false",
          id: `${idPrefix}-${p.code}-${r.value}`,
          dataset: { phase: p.code, value: String(r.value) },
          onclick: () => choose(p.code, r.value),
        }, // the name comes from the content ("Heel strike (HS): 2 — Safe, not entirely physiological"),
        // so it contains the visible number and meaning (WCAG 2.5.3 Label in Name)
        h("span.sr-only", `${p.label} (${p.code}): `),
        h("span.pad-value", String(r.value)),
        h("span.sr-only", "—"),
        h("span.pad-meaning", r.meaning),
        keys[p.code][i] ? h("span.pad-key", { "aria-hidden": "true" }, `key ${keys[p.code][i].toUpperCase()}`) : null,
      ),
    );
    return h(
      "div.pad-row",
      { role: "radiogroup", "aria-label": `${p.label} (${p.code})` },
      h("div.pad-phase", { "aria-hidden": "true" }, p.code, h("small", p.label)),
      buttons[p.code],
    );
  });
  const el = h(`div.pads${compact ? ".pads-compact" : ""}`, rows);

  function paint() {
    for (const [code, list] of Object.entries(buttons)) {
      for (const b of list) b.setAttribute("aria-checked", String(values[code] === Number(b.dataset.value)));
    }
  }
  /**
   * @param {string} code
   * @param {number} value
   */
  function choose(code, value) {
    values[code] = value;
    paint();
    onChange({ ...values });
  }
  return {
    el,
    /** the chosen ratings (live: read, do not keep) */
    values,
    /** @param {PadValues | null | undefined} next */
    set(next) {
      for (const k of Object.keys(values)) delete values[k];
      Object.assign(values, next || {});
      paint();
    },
    reset() {
      this.set({});
    },
    /** Every phase rated. */
    complete() {
      return meta.phases.every((p) => values[p.code]);
    },
    /** @param {boolean} disabled */
    setDisabled(disabled) {
      for (const list of Object.values(buttons)) for (const b of list) b.disabled = disabled;
    },
    /**
     * Handle a shortcut key; returns true when it was one.
     * @param {KeyboardEvent} event
     */
    keydown(event) {
      if (event.ctrlKey || event.metaKey || event.altKey || typingIn(event)) return false;
      const key = event.key.toLowerCase();
      for (const [code, row] of Object.entries(keys)) {
        const i = row.indexOf(key);
        if (i >= 0 && !buttons[code][i].disabled) {
          choose(code, meta.ratings[i].value);
          return true;
        }
      }
      return false;
    },
  };
}

/**
 * The line that names the pads' keys.
 * @param {Meta} meta
 */
export function padsHelp(meta) {
  return h(
    "p.kbd-help",
    "Keys: ",
    Object.entries(padKeys(meta)).map(([code, keys]) =>
      h(
        "span",
        ` ${code} `,
        keys.map((k) => h("kbd", k.toUpperCase())),
        " ",
      ),
    ),
  );
}
