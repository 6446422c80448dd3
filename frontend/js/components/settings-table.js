// @ts-check
// The current settings with device range and step; the recommended setting is marked ◀.

import { h } from "../dom.js";
import { fmtRange, fmtValue } from "../meta.js";

/** @import { Meta } from "../meta.js" */
/** @import { Bounds } from "./settings-editor.js" */

/**
 * @param {Meta} meta
 * @param {object} [options]
 * @param {string} [options.caption]  the table's caption (for screen readers)
 * @param {string} [options.valueHeading]
 * @param {boolean} [options.compact]  without the range and step columns
 */
export function settingsTable(meta, { caption = "Current settings", valueHeading = "Now", compact = false } = {}) {
  const body = h("tbody");
  const fixed = h("p.small.muted");
  const el = h(
    "div",
    h(
      "table.settings",
      { "data-testid": "settings-table" },
      h("caption.sr-only", caption),
      h(
        "thead",
        h(
          "tr",
          h("th", { scope: "col" }, "Setting"),
          h("th.num", { scope: "col" }, valueHeading),
          compact ? null : h("th.num", { scope: "col" }, "Range"),
          compact ? null : h("th.num", { scope: "col" }, "Step"),
        ),
      ),
      body,
    ),
    fixed,
  );

  /**
   * @param {Record<string, number> | null | undefined} values
   * @param {object} [options]
   * @param {string | null} [options.marked]  key of the recommended setting
   * @param {Bounds | null} [options.bounds]  the subject's safety bounds (shown as the range)
   * @param {Record<string, number> | null} [options.fixedValues]  values of the fixed settings
   * @param {Record<string, number> | null} [options.compare]  values to diff (rows that differ are highlighted)
   */
  function update(values, { marked = null, bounds = {}, fixedValues = null, compare = null } = {}) {
    body.replaceChildren(
      ...meta.settings.map((spec) => {
        const b = bounds?.[spec.key];
        const range = b
          ? fmtRange({ ...spec, lo: Number(b[0] ?? b.lo), hi: Number(b[1] ?? b.hi) }) + " (subject)"
          : fmtRange(spec);
        const differs = compare && Math.abs(Number(compare[spec.key]) - Number(values?.[spec.key])) > 1e-9;
        return h(
          "tr",
          { class: marked === spec.key || differs ? "highlight" : null, dataset: { key: spec.key } },
          h(
            "th",
            { scope: "row", class: marked === spec.key ? "mark-target" : null },
            spec.label,
            h("span.sym-tag", spec.symbol),
          ),
          h("td.num", fmtValue(spec, values?.[spec.key])),
          compact ? null : h("td.num.small", range),
          compact ? null : h("td.num.small", fmtValue(spec, spec.step)),
        );
      }),
    );
    const fx = fixedValues || {};
    fixed.textContent =
      meta.fixed_settings.map((s) => `${s.label} ${fmtValue(s, fx[s.key] ?? s.default)}`).join(" · ") + " (fixed)";
  }
  return { el, update };
}
