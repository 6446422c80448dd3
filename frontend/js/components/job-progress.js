// @ts-check
// A job's progress bar (0–100 %) with its status and message, fed by job_progress events.

import { h } from "../dom.js";
import { jobStatusLabel, loadedMeta } from "../meta.js";

/** @import { Meta } from "../meta.js" */

const SAYS_STATUS = new Set(["queued", "started", "running", "done", "succeeded", "failed"]);

/**
 * A job as the server sends it (GET /jobs/{id}, job_progress events).
 * @typedef {{ id: number, status: string, progress?: number | null, message?: string | null,
 *   error?: string | null, result?: any }} Job
 */

/**
 * @param {object} [options]
 * @param {string} [options.label]  the bar's accessible name
 * @param {string} [options.testid]  the bar's data-testid
 * @param {string} [options.textTestid]  the status line's data-testid
 * @param {Meta | null} [options.meta]  words the statuses (default: GET /meta as loaded by the app)
 */
export function jobProgress({
  label = "Job progress",
  testid = "job-progress",
  textTestid = "job-text",
  meta = loadedMeta(),
} = {}) {
  const bar = h("div");
  const meter = h(
    "div.progress",
    {
      role: "progressbar",
      "aria-label": label,
      "aria-valuemin": 0,
      "aria-valuemax": 100,
      "aria-valuenow": 0,
      "data-testid": testid,
    },
    bar,
  );
  const text = h("p", { "aria-live": "polite", "data-testid": textTestid });
  const el = h("div.stack.job", { hidden: true }, meter, text);
  return {
    el,
    /** @param {Job} job */
    update(job) {
      el.hidden = false;
      const pct = Math.round((job.status === "succeeded" ? 1 : Number(job.progress) || 0) * 100);
      bar.style.width = `${pct}%`;
      meter.setAttribute("aria-valuenow", String(pct));
      meter.setAttribute("aria-valuetext", `${pct} % — ${job.status}`);
      const what = jobStatusLabel(meta, job.status);
      // the server's lifecycle messages (services/jobs.py: "queued", "started", "done", "failed")
      // only repeat the status ("Done · 100 % · done"); a progress message ("loading training data") is shown
      const message = job.message && !SAYS_STATUS.has(job.message.trim().toLowerCase()) ? job.message : "";
      text.textContent =
        `Job ${job.id}: ${what} · ${pct} %` + (message ? ` · ${message}` : "") + (job.error ? ` — ${job.error}` : "");
      text.className = job.status === "failed" ? "form-error" : "";
    },
  };
}
