// The paper's vocabulary from GET /api/v1/meta, and formatting of settings in physical units.

import { api } from "./api.js";

let cached = null;

export async function loadMeta() {
  if (!cached)
    cached = api.get("/meta").catch((err) => {
      cached = null;
      throw err;
    });
  return cached;
}

const UNIT_SUFFIX = { deg: "°", "km/h": " km/h", kg: " kg", "%": " %", cm: " cm", "-": "" };

/** The strategies a live trial (or a model version) may run, the default first. */
export function liveStrategies(meta) {
  const live = (meta.strategies || []).filter((s) => s.live);
  return [...live.filter((s) => s.default), ...live.filter((s) => !s.default)];
}

/** The words of a strategy name ("forward" → "forward sensitivity"); the name if unknown. */
export function strategyLabel(meta, name) {
  return (meta.strategies || []).find((s) => s.name === name)?.label || name;
}

/** {code, headline, explanation} of a stop reason; records from before reasons were stored
 * stopped because the model predicted no further improvement ("converged"). */
export function stopReason(meta, code) {
  const reasons = meta.stop_reasons || [];
  return reasons.find((r) => r.code === (code || "converged")) || { code, headline: `Stop: ${code}`, explanation: "" };
}

/** The one-line meaning of a trial event kind, or "" when the server does not list it. */
export function eventMeaning(meta, kind) {
  return (meta.event_kinds || []).find((e) => e.kind === kind)?.meaning || "";
}

export function specOf(meta, key) {
  return meta.settings.find((s) => s.key === key) || meta.fixed_settings.find((s) => s.key === key);
}

/** "45°", "2.1 km/h", "0.55", "25 kg". */
export function fmtValue(spec, value) {
  if (value === null || value === undefined || Number.isNaN(Number(value))) return "–";
  const digits = spec ? spec.decimals : 2;
  const text = Number(value).toFixed(digits).replace("-", "−");
  return text + (spec ? (UNIT_SUFFIX[spec.unit] ?? ` ${spec.unit}`) : "");
}

/** A signed difference: "+6°", "−0.5 km/h". */
export function fmtDelta(spec, delta) {
  const sign = delta > 0 ? "+" : delta < 0 ? "−" : "±";
  return sign + fmtValue(spec, Math.abs(delta));
}

export function fmtRange(spec) {
  return `${fmtValue(spec, spec.lo)} – ${fmtValue(spec, spec.hi)}`;
}

/** Settings that differ between two mappings: [{spec, from, to}]. */
export function changes(meta, from, to) {
  return meta.settings
    .filter((s) => from && to && Math.abs(Number(to[s.key]) - Number(from[s.key])) > 1e-9)
    .map((s) => ({ spec: s, from: from[s.key], to: to[s.key] }));
}

export function arrow(direction) {
  return direction > 0 ? "▲" : direction < 0 ? "▼" : "";
}

export function fmtTime(iso) {
  if (!iso) return "–";
  const d = new Date(iso);
  return d.toLocaleString(undefined, { dateStyle: "medium", timeStyle: "short" });
}
