// @ts-check
// Upload the robot's recording of a condition (CSV or JSON file, POST /conditions/{id}/recording):
// the file, the transient left out of the features (s; 0 for a recording of the steady walk only)
// and an optional saved channel map (GET /channel-maps). Errors name the file, row and column.

import { ApiError, api, describe } from "../api.js";
import { h } from "../dom.js";

/** @import { Meta } from "../meta.js" */

let seq = 0;

/**
 * @param {Meta} meta
 * @param {object} options
 * @param {() => number} options.conditionId  the condition the recording is of, at upload time
 * @param {(recording: any) => void} [options.onStored]  with the stored recording (the server's answer)
 */
export function recordingUpload(meta, { conditionId, onStored = () => {} }) {
  const id = `rec-up-${++seq}`;
  const transientDefault = Number(meta.timing?.transient_s ?? 15);
  const file = h("input", {
    id: `${id}-file`,
    type: "file",
    accept: ".csv,.json,text/csv,application/json",
    required: true,
  });
  const transient = h("input", {
    id: `${id}-transient`,
    type: "number",
    min: "0",
    step: "any",
    inputmode: "decimal",
    value: String(transientDefault),
    "aria-describedby": `${id}-transient-help`,
  });
  const mapSel = h(
    "select",
    { id: `${id}-map`, "aria-describedby": `${id}-map-help` },
    h("option", { value: "" }, "None: gaitloop names and common aliases"),
  );
  const note = h("p.small", { "aria-live": "polite", "data-testid": "upload-note" });
  const error = h("p.form-error", { role: "alert" });
  const send = h("button", { type: "submit" }, "Upload recording");

  api
    .get("/channel-maps")
    .then((maps) => {
      for (const m of maps) mapSel.append(h("option", { value: m.name }, `${m.name} (${m.scope})`));
    })
    .catch(() => {
      /* no saved maps to offer: the upload works without one */
    });

  /** @param {SubmitEvent} e */
  async function upload(e) {
    e.preventDefault();
    error.textContent = "";
    note.textContent = "";
    const f = file.files?.[0];
    const seconds = Number(transient.value);
    if (!f) {
      error.textContent = "Choose the recording file (CSV or JSON).";
      file.focus();
      return;
    }
    if (transient.value.trim() === "" || !Number.isFinite(seconds) || seconds < 0) {
      error.textContent = "Transient: a number of seconds, 0 or more.";
      transient.focus();
      return;
    }
    const json = /\.json$/i.test(f.name) || f.type === "application/json";
    const params = new URLSearchParams({ transient_s: String(seconds), filename: f.name });
    if (mapSel.value) params.set("channel_map_name", mapSel.value);
    send.disabled = true;
    note.textContent = `Uploading ${f.name}…`;
    try {
      const path = `/conditions/${conditionId()}/recording?${params}`;
      const data = await api.upload(path, f, json ? "application/json" : "text/csv");
      note.textContent =
        `✓ Stored ${f.name}: ${data.duration_s.toFixed(1)} s at ${data.sample_rate} Hz, ` +
        `features after ${data.transient_s ?? seconds} s transient.`;
      onStored(data);
    } catch (err) {
      note.textContent = "";
      error.textContent = err instanceof ApiError && err.status === 0 ? "The server cannot be reached." : describe(err);
    } finally {
      send.disabled = false;
    }
  }

  const el = h(
    "form.stack.recording-upload",
    { "aria-labelledby": `${id}-title`, onsubmit: upload },
    h("h3", { id: `${id}-title` }, "Upload the robot's recording"),
    h("label", { for: file.id }, "Recording file (CSV or JSON)"),
    file,
    h("label", { for: transient.id }, "Transient (s)"),
    transient,
    h(
      "p.small.muted",
      { id: `${id}-transient-help` },
      `Seconds at the start left out of the features: ${transientDefault} s after a change of settings, ` +
        "0 if the file holds only the steady walk.",
    ),
    h("label", { for: mapSel.id }, "Channel map (optional)"),
    mapSel,
    h(
      "p.small.muted",
      { id: `${id}-map-help` },
      "For files whose columns have other names; units such as degrees or N·mm are converted.",
    ),
    error,
    h("div.row", send),
    note,
  );
  return {
    el,
    reset: () => {
      error.textContent = "";
      note.textContent = "";
      file.value = "";
      transient.value = String(transientDefault);
    },
  };
}
