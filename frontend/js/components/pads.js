// Four phase pads (HS, MS, TO, MSW) × ratings 1/2/3 with the paper's meanings (§IV-B).
//
// Keyboard: the keys mirror the pads' grid — HS 1 2 3, MS Q W E, TO A S D, MSW Z X C.

import { h, typingIn } from "../dom.js";

export const PAD_KEYS = { HS: ["1", "2", "3"], MS: ["q", "w", "e"], TO: ["a", "s", "d"], MSW: ["z", "x", "c"] };

/**
 * @param meta  GET /meta (phases, ratings)
 * @param opts.onChange(values)  called with {HS: 1..3 | undefined, …} after every change
 * @param opts.idPrefix  prefix for element ids
 * @param opts.compact  hide the meanings under the numbers
 * @returns {{el, values, set(values), reset(), complete(), setDisabled(bool), keydown(event): boolean}}
 */
export function ratingPads(meta, { onChange = () => {}, idPrefix = "pad", compact = false } = {}) {
  const values = {};
  const buttons = {};
  const meaning = Object.fromEntries(meta.ratings.map((r) => [r.value, r.meaning]));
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
        h("span.pad-meaning", meaning[r.value]),
        h("span.pad-key", { "aria-hidden": "true" }, `key ${PAD_KEYS[p.code][i].toUpperCase()}`),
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
  function choose(code, value) {
    values[code] = value;
    paint();
    onChange({ ...values });
  }
  return {
    el,
    values,
    set(next) {
      for (const k of Object.keys(values)) delete values[k];
      Object.assign(values, next || {});
      paint();
    },
    reset() {
      this.set({});
    },
    complete() {
      return meta.phases.every((p) => values[p.code]);
    },
    setDisabled(disabled) {
      for (const list of Object.values(buttons)) for (const b of list) b.disabled = disabled;
    },
    /** Handle a shortcut key; returns true when it was one. */
    keydown(event) {
      if (event.ctrlKey || event.metaKey || event.altKey || typingIn(event)) return false;
      const key = event.key.toLowerCase();
      for (const [code, keys] of Object.entries(PAD_KEYS)) {
        const i = keys.indexOf(key);
        if (i >= 0 && !buttons[code][i].disabled) {
          choose(code, i + 1);
          return true;
        }
      }
      return false;
    },
  };
}

export function padsHelp() {
  return h(
    "p.kbd-help",
    "Keys: ",
    Object.entries(PAD_KEYS).map(([code, keys]) =>
      h(
        "span",
        ` ${code} `,
        keys.map((k) => h("kbd", k.toUpperCase())),
        " ",
      ),
    ),
  );
}
