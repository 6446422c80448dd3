// @ts-check
// The trial timeline as in the paper's Fig. 6: the sum of the four ratings (4–12) after each
// number of adaptations; under each adaptation the applied change (s3↑) and the clinician's
// ✓ / ✗ / ? on the recommendation; the therapist's "physiological" square and the algorithm's
// stop diamond. Symbols and words carry the meaning; colour only repeats it.

import { h, svg } from "../dom.js";
import { answerLabel, fmtValue, ratingsSumRange, specOf, stopReason } from "../meta.js";

/** @import { Meta } from "../meta.js" */
/** @import { Step, Trial } from "../trial.js" */

/**
 * How an answer to a recommendation is drawn: its symbol, colour and the word joining it to "the
 * recommendation" ("Agree with …", "Unsure about …"). The answers and their words are the
 * server's (GET /meta answers); an answer drawn here without a mark gets a neutral one.
 * @type {Record<string, { sym: string, color: string, about: string }>}
 */
const ANSWER_MARKS = {
  agree: { sym: "✓", color: "#009e73", about: "with" },
  disagree: { sym: "✗", color: "#d55e00", about: "with" },
  unsure: { sym: "?", color: "#0072b2", about: "about" },
};

/**
 * The symbol, colour and joining word of an answer.
 * @param {string} value
 */
export function answerMark(value) {
  return ANSWER_MARKS[value] || { sym: "•", color: "#555555", about: "about" };
}

/**
 * "s3↑" per changed setting, and a readable sentence.
 * @param {Meta} meta
 * @param {Step["applied_change"]} change
 */
export function changeLabel(meta, change) {
  const items = Object.entries(change?.changes || {}).map(([key, c]) => {
    const spec = specOf(meta, key);
    const up = c.to > c.from;
    return {
      short: `${spec?.symbol || key}${up ? "↑" : "↓"}`,
      long: `${spec?.label || key} ${fmtValue(spec, c.from)} → ${fmtValue(spec, c.to)}`,
    };
  });
  return { short: items.map((i) => i.short).join(" "), long: items.map((i) => i.long).join(", ") };
}

const W = 960;
const H = 270;
const PAD = { l: 56, r: 20, t: 28, b: 86 };

/** @param {Meta} meta */
export function timeline(meta) {
  const el = h("div.timeline");
  const list = h("ol.sr-only", { "aria-label": "Timeline entries" });
  // the sum of one walk's ratings: 4 (all phases rated 1) to 12 (all rated 3, physiological)
  const [lo, hi] = ratingsSumRange(meta);
  const gridStep = Math.max(1, Math.round((hi - lo) / 4));

  /** @param {Trial | null | undefined} trial */
  function render(trial) {
    const steps = trial?.steps || [];
    const n = Math.max(6, steps.length);
    /** @param {number} i */
    const x = (i) => PAD.l + 24 + (i / (n - 0.5)) * (W - PAD.l - PAD.r - 24);
    /** @param {number} v */
    const y = (v) => PAD.t + (1 - (v - lo) / (hi - lo || 1)) * (H - PAD.t - PAD.b);
    const baseY = H - PAD.b;
    /** @type {SVGElement[]} */
    const parts = [];
    /** @type {HTMLElement[]} */
    const entries = [];
    for (let v = lo; v <= hi; v += gridStep) {
      parts.push(
        svg("line", {
          x1: PAD.l,
          x2: W - PAD.r,
          y1: y(v),
          y2: y(v),
          stroke: v === hi ? "#009e73" : "#e3e5e8",
          "stroke-dasharray": v === hi ? "4 4" : null,
        }),
      );
      parts.push(
        svg("text", { x: PAD.l - 10, y: y(v) + 5, "text-anchor": "end", "font-size": 15, fill: "#4f5660" }, String(v)),
      );
    }
    parts.push(
      svg(
        "text",
        {
          x: 14,
          y: PAD.t + (baseY - PAD.t) / 2,
          transform: `rotate(-90 14 ${PAD.t + (baseY - PAD.t) / 2})`,
          "text-anchor": "middle",
          "font-size": 14,
          fill: "#4f5660",
        },
        "sum of ratings",
      ),
    );
    parts.push(svg("line", { x1: PAD.l, x2: W - PAD.r, y1: baseY, y2: baseY, stroke: "#1b1f24" }));
    for (let i = 0; i < n; i += 1) {
      parts.push(
        svg("text", { x: x(i), y: baseY + 18, "text-anchor": "middle", "font-size": 13, fill: "#4f5660" }, String(i)),
      );
    }
    parts.push(
      svg("text", { x: W - PAD.r, y: H - 4, "text-anchor": "end", "font-size": 13, fill: "#4f5660" }, "adaptations →"),
    );
    const rated = steps.filter((s) => s.ratings_sum !== null && s.ratings_sum !== undefined);
    if (rated.length > 1) {
      parts.push(
        svg("polyline", {
          points: rated.map((s) => `${x(s.index)},${y(Number(s.ratings_sum))}`).join(" "),
          fill: "none",
          stroke: "#1b1f24",
          "stroke-width": 2,
        }),
      );
    }
    for (const s of steps) {
      const hasSum = s.ratings_sum !== null && s.ratings_sum !== undefined;
      const cy = hasSum ? y(Number(s.ratings_sum)) : baseY - 8;
      const bits = [
        `after ${s.index} adaptation${s.index === 1 ? "" : "s"}: ` +
          (hasSum ? `sum of ratings ${s.ratings_sum}` : "not rated"),
      ];
      if (hasSum) {
        parts.push(
          svg(
            "circle",
            {
              cx: x(s.index),
              cy,
              r: 8,
              fill: "#1b1f24",
              class: "tl-point",
              "data-step": s.index,
              "data-sum": s.ratings_sum,
            },
            svg("title", {}, `Step ${s.index}: sum ${s.ratings_sum}`),
          ),
        );
      }
      if (s.therapist_physiological) {
        parts.push(
          svg(
            "rect",
            {
              x: x(s.index) - 14,
              y: cy - 14,
              width: 28,
              height: 28,
              fill: "none",
              stroke: "#0072b2",
              "stroke-width": 3,
              class: "tl-square",
              "data-step": s.index,
            },
            svg("title", {}, "Therapist: physiological gait reached"),
          ),
        );
        bits.push("therapist: physiological (square)");
      }
      if (s.algorithm_stop) {
        const why = stopReason(meta, s.recommendation?.reason);
        const cx = x(s.index);
        const top = cy - 30;
        parts.push(
          svg(
            "polygon",
            {
              points: `${cx},${top - 11} ${cx + 11},${top} ${cx},${top + 11} ${cx - 11},${top}`,
              fill: "#cc79a7",
              stroke: "#1b1f24",
              "stroke-width": 1.5,
              class: "tl-diamond",
              "data-step": s.index,
            },
            svg("title", {}, `Algorithm: ${why.headline}`),
          ),
        );
        bits.push(`algorithm: ${why.headline} (diamond)`);
      }
      const ax = s.applied_change ? x(s.index + 0.5) : x(s.index);
      if (s.applied_change) {
        const lab = changeLabel(meta, s.applied_change);
        const own = s.applied_change.source === "clinician";
        parts.push(
          svg(
            "text",
            {
              x: ax,
              y: baseY + 42,
              "text-anchor": "middle",
              "font-size": 16,
              "font-weight": 700,
              fill: "#1b1f24",
              class: "tl-change",
              "data-step": s.index,
              "font-style": own ? "italic" : null,
            },
            lab.short + (own ? "*" : ""),
            svg("title", {}, (own ? "Clinician's own change: " : "Applied: ") + lab.long),
          ),
        );
        bits.push(`then ${own ? "own change" : "applied"} ${lab.long}`);
      }
      if (s.response) {
        const a = answerMark(s.response);
        const word = answerLabel(meta, s.response).toLowerCase();
        parts.push(
          svg(
            "text",
            {
              x: ax,
              y: baseY + 68,
              "text-anchor": "middle",
              "font-size": 22,
              "font-weight": 900,
              fill: a.color,
              class: "tl-answer",
              "data-step": s.index,
              "data-answer": s.response,
            },
            a.sym,
            svg("title", {}, `Response to the recommendation: ${word}`),
          ),
        );
        bits.push(`response ${word} (${a.sym})`);
      }
      entries.push(h("li", { "data-step": s.index }, bits.join("; ")));
    }
    const legendY = 16;
    const lx = PAD.l;
    const legend = [
      svg("circle", { cx: lx + 6, cy: legendY - 5, r: 6, fill: "#1b1f24" }),
      svg("text", { x: lx + 18, y: legendY, "font-size": 13 }, "sum of ratings"),
      svg("rect", {
        x: lx + 130,
        y: legendY - 12,
        width: 14,
        height: 14,
        fill: "none",
        stroke: "#0072b2",
        "stroke-width": 2.5,
      }),
      svg("text", { x: lx + 150, y: legendY, "font-size": 13 }, "therapist: physiological gait"),
      svg("polygon", {
        points: [
          [lx + 348, legendY - 13],
          [lx + 356, legendY - 5],
          [lx + 348, legendY + 3],
          [lx + 340, legendY - 5],
        ].join(" "),
        fill: "#cc79a7",
        stroke: "#1b1f24",
      }),
      svg("text", { x: lx + 364, y: legendY, "font-size": 13 }, "algorithm: stop"),
      svg("text", { x: lx + 480, y: legendY, "font-size": 13 }, "✓ ✗ ? answer · s3↑ change · * own change"),
    ];
    const summary = rated.length
      ? `Trial timeline: ${rated.length} rated step${rated.length === 1 ? "" : "s"}, ` +
        `latest sum ${rated[rated.length - 1].ratings_sum} of ${hi}.`
      : "Trial timeline: no ratings yet.";
    const chart = svg(
      "svg",
      { viewBox: `0 0 ${W} ${H}`, role: "img", "aria-label": summary, "data-testid": "timeline-svg" },
      legend,
      parts,
    );
    list.replaceChildren(...entries);
    el.replaceChildren(chart, list);
  }
  return { el, render };
}
