// @ts-check
// Live joint-angle plot over the gait cycle (Canvas): hip and knee, left and right, against the
// gait index (0–100 % of one stride) with the four rated phase windows shaded (paper Fig. 5).

import { h, stateBlock } from "../dom.js";

/** @import { Meta } from "../meta.js" */

/**
 * A `measurement` event of a live stream: parallel arrays of decimated samples (docs/api.md).
 * @typedef {{ rate_hz?: number, gait_index?: number[], [channel: string]: unknown }} Measurement
 */

/** @typedef {{ g: number, [trace: string]: number | undefined }} Sample  g: the gait index */

const TRACES = [
  { key: "hip_angle_left", label: "Hip left", color: "#0072b2", dash: [] },
  { key: "hip_angle_right", label: "Hip right", color: "#56b4e9", dash: [8, 5] },
  { key: "knee_angle_left", label: "Knee left", color: "#d55e00", dash: [] },
  { key: "knee_angle_right", label: "Knee right", color: "#e69f00", dash: [8, 5] },
];
const KEEP_CYCLES = 3;
const Y_MIN = -30;
const Y_MAX = 80;

/**
 * @param {Meta} meta  GET /meta (phases with windows)
 * @param {object} [texts]
 * @param {string} [texts.title]  the canvas's accessible name starts with it
 * @param {string} [texts.emptyTitle]  what the empty state says before any signal arrives
 * @param {string} [texts.emptyDetail]
 */
export function jointPlot(
  meta,
  {
    title = "Joint angles over the gait cycle",
    emptyTitle = "Waiting for the device's signals…",
    emptyDetail = "",
  } = {},
) {
  const canvas = h("canvas", {
    role: "img",
    "aria-label": `${title}: hip and knee angles, left and right, in degrees, against the gait index`,
  });
  const status = h("p.small.muted", { "data-testid": "plot-status" }, "");
  const empty = h("div.plot-empty", stateBlock("empty", emptyTitle, emptyDetail));
  const legend = h(
    "div.legend",
    { "aria-hidden": "true" },
    TRACES.map((t) => h(`span${t.dash.length ? ".dashed" : ""}`, { style: `--c:${t.color}` }, t.label)),
  );
  const el = h("div.plot", legend, empty, canvas, status);
  canvas.hidden = true;

  /** @type {Sample[][]} the last cycles, the current one last */
  let cycles = [[]];
  /** @type {number | null} */
  let lastG = null;
  let samples = 0;
  let pending = false;

  /** @param {Measurement} m */
  function push(m) {
    const gait = m.gait_index || [];
    const n = gait.length;
    for (let i = 0; i < n; i += 1) {
      const g = gait[i];
      if (lastG !== null && g < lastG - 40) {
        cycles.push([]);
        if (cycles.length > KEEP_CYCLES + 1) cycles.shift();
      }
      lastG = g;
      /** @type {Sample} */
      const s = { g };
      for (const t of TRACES) s[t.key] = /** @type {number[] | undefined} */ (m[t.key])?.[i];
      cycles[cycles.length - 1].push(s);
    }
    samples += n;
    if (n && canvas.hidden) {
      canvas.hidden = false;
      empty.hidden = true;
    }
    status.textContent = `live · ${m.rate_hz ? Math.round(m.rate_hz) : "?"} Hz · ${samples} samples`;
    if (!pending) {
      pending = true;
      requestAnimationFrame(draw);
    }
  }

  function draw() {
    pending = false;
    const rect = canvas.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(300, rect.width);
    const hgt = Math.max(180, rect.height);
    canvas.width = Math.round(w * dpr);
    canvas.height = Math.round(hgt * dpr);
    const c = canvas.getContext("2d");
    if (!c) return;
    c.setTransform(dpr, 0, 0, dpr, 0, 0);
    c.clearRect(0, 0, w, hgt);
    const pad = { l: 44, r: 24, t: 20, b: 26 };
    const x = (g) => pad.l + (g / 100) * (w - pad.l - pad.r);
    const y = (v) => pad.t + (1 - (v - Y_MIN) / (Y_MAX - Y_MIN)) * (hgt - pad.t - pad.b);
    c.font = "13px system-ui, sans-serif";
    for (const p of meta.phases) {
      c.fillStyle = "rgba(0, 114, 178, 0.08)";
      c.fillRect(x(p.window[0]), pad.t, x(p.window[1]) - x(p.window[0]), hgt - pad.t - pad.b);
      c.fillStyle = "#1b1f24";
      c.fillText(p.code, x(p.window[0]) + 3, pad.t - 5);
    }
    c.strokeStyle = "#c9ccd1";
    c.fillStyle = "#4f5660";
    c.lineWidth = 1;
    for (let v = -20; v <= Y_MAX; v += 20) {
      c.beginPath();
      c.moveTo(pad.l, y(v));
      c.lineTo(w - pad.r, y(v));
      c.stroke();
      c.fillText(`${v}°`, 4, y(v) + 4);
    }
    c.textAlign = "center";
    for (let g = 0; g <= 100; g += 25) c.fillText(`${g} %`, x(g), hgt - 6);
    c.textAlign = "left";
    cycles.forEach((cycle, ci) => {
      const latest = ci === cycles.length - 1;
      c.globalAlpha = latest ? 1 : 0.25;
      for (const t of TRACES) {
        c.strokeStyle = t.color;
        c.setLineDash(t.dash);
        c.lineWidth = latest ? 3 : 2;
        c.beginPath();
        let started = false;
        for (const s of cycle) {
          const v = s[t.key];
          if (v === undefined || v === null) continue;
          if (!started) c.moveTo(x(s.g), y(v));
          else c.lineTo(x(s.g), y(v));
          started = true;
        }
        c.stroke();
      }
    });
    c.globalAlpha = 1;
    c.setLineDash([]);
  }

  return {
    el,
    push,
    clear() {
      cycles = [[]];
      lastG = null;
      samples = 0;
      canvas.hidden = true;
      empty.hidden = false;
      status.textContent = "";
    },
  };
}
