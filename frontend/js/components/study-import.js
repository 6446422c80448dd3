// @ts-check
// Researcher — "Import a study": a zip holding manifest.csv and the recordings it names
// (docs/study-import.md) is uploaded to POST /study/imports after a confirmation (it changes what
// other users see), imported by a job whose progress is followed over its SSE stream, then
// summarised: what was imported, "already imported" (same manifest and files), or every problem
// of a refused import by row and column. Earlier imports are listed, newest first.

import { ApiError, api, describe } from "../api.js";
import { clear, field, h } from "../dom.js";
import { fmtTime, jobIsFinal, loadedMeta } from "../meta.js";
import { LiveStream, CONNECTION } from "../events.js";
import { connectionBanner } from "../ui.js";
import { jobProgress } from "./job-progress.js";

const MAX_BYTES = 512 * 2 ** 20; // the server's limit (api/routes/study_imports.py)

/** @import { Meta } from "../meta.js" */

const plural = (n, one, many = `${one}s`) => `${n} ${n === 1 ? one : many}`;

/** "NAME=USERNAME, …" as the server reads it; the first malformed item, or null. */
export function badRaterItem(text) {
  for (const item of text
    .split(",")
    .map((p) => p.trim())
    .filter(Boolean)) {
    const [name, ...rest] = item.split("=");
    if (!rest.length || !name.trim() || !rest.join("=").trim()) return item;
  }
  return null;
}

/** One line on what an import did (or is doing). */
export function outcome(imp) {
  const s = imp.summary || {};
  switch (imp.status) {
    case "imported": {
      const reused = s.subjects_reused ? ` (${plural(s.subjects_reused, "existing subject")} reused)` : "";
      return (
        `Imported: ${plural(s.subjects_created ?? 0, "new subject")}${reused}, ` +
        `${plural(s.sessions ?? 0, "session")}, ${plural(s.conditions ?? 0, "condition")}, ` +
        plural(s.ratings ?? 0, "rating")
      );
    }
    case "unchanged":
      return `Already imported${s.previous_import ? ` (import #${s.previous_import})` : ""}; nothing changed`;
    case "refused":
      return `Nothing was imported: ${plural(imp.problems?.length ?? 0, "problem")}`;
    case "failed":
      return `The import failed and nothing was stored${imp.job?.error ? `: ${imp.job.error}` : ""}`;
    default:
      return imp.job ? `${imp.status} · ${Math.round((Number(imp.job.progress) || 0) * 100)} %` : imp.status;
  }
}

function dataTable(testid, caption, head, rows) {
  return h(
    "table",
    { "data-testid": testid },
    h("caption", caption),
    h(
      "thead",
      h(
        "tr",
        head.map((t) => h("th", { scope: "col" }, t)),
      ),
    ),
    h(
      "tbody",
      rows.map(([first, ...rest]) =>
        h(
          "tr",
          h("th", { scope: "row" }, String(first)),
          rest.map((c) => h("td", String(c))),
        ),
      ),
    ),
  );
}

/**
 * POST the zip as the request body; the import (202) or an ApiError.
 * @param {File} file
 * @param {string} raters  "NAME=USERNAME,…" or ""
 */
function sendZip(file, raters) {
  const q = new URLSearchParams({ filename: file.name });
  if (raters) q.set("raters", raters);
  return api.upload(`/study/imports?${q}`, file, "application/zip");
}

/**
 * The "Import a study" card; returns { el, close() } (close ends the job's stream).
 * @param {{ meta?: Meta | null }} [options]  GET /meta (default: as loaded by the app)
 */
export function studyImport({ meta = loadedMeta() } = {}) {
  /** @param {string} status */
  const done = (status) => jobIsFinal(meta, status);
  const file = h("input", {
    type: "file",
    id: "imp-file",
    name: "zip",
    accept: ".zip,application/zip",
    "data-testid": "import-file",
  });
  const raters = h("input", {
    id: "imp-raters",
    name: "raters",
    autocomplete: "off",
    spellcheck: "false",
    placeholder: "e.g. T1=anna.m, T2=ben.k",
    "data-testid": "import-raters",
  });
  const start = h("button.primary", { type: "submit", "data-testid": "import-start" }, "Import…");
  const error = h("p.form-error", { role: "alert", "data-testid": "import-error" });
  const note = h("p.small", { "aria-live": "polite", "data-testid": "import-note" });
  const question = h("p", { id: "imp-confirm-text" });
  const yes = h(
    "button.primary",
    { type: "button", "data-testid": "import-confirm", onclick: () => upload() },
    "Import",
  );
  const no = h("button", { type: "button", "data-testid": "import-cancel", onclick: () => cancel() }, "Cancel");
  const confirmBox = h(
    "div.import-confirm",
    { hidden: true, role: "group", "aria-labelledby": "imp-confirm-text", "data-testid": "import-confirm-box" },
    question,
    h("div.row", yes, no),
  );
  // the export's bar on this page is "Job progress"
  const progress = jobProgress({
    label: "Import progress",
    testid: "import-progress",
    textTestid: "import-job-text",
    meta,
  });
  const result = h("div.stack", { "aria-live": "polite", "data-testid": "import-result" });
  const list = h("div", { "data-testid": "import-list" });
  /** @type {LiveStream | null} */
  let stream = null;
  /** @type {File | null} */
  let chosen = null;

  const form = h(
    "form.stack",
    {
      "aria-label": "Import a study",
      novalidate: true,
      onsubmit: (e) => {
        e.preventDefault();
        ask();
      },
    },
    h(
      "div.import-fields",
      field(
        "Study zip",
        file,
        "manifest.csv (at the top or in one folder) and the recording files it names, " +
          "or a data package exported by gaitloop with signal files.",
      ),
      field(
        "Raters who have accounts (optional)",
        raters,
        "NAME=USERNAME, comma separated: a rater named in the manifest's rating columns who has an account " +
          "here. Other raters must be pseudonymous codes (e.g. T1); they become rater codes nobody signs in as.",
      ),
    ),
    h("div.row", start),
  );

  const el = h(
    "section.card.stack.study-import",
    { "aria-labelledby": "imp-title", "data-testid": "import-card" },
    h("h2", { id: "imp-title" }, "Import a study"),
    h(
      "p.small.muted",
      "Bring a study collected elsewhere into the database: a zip holding manifest.csv (one row per " +
        "condition: subject, session, settings, recording file, each rater's four ratings; columns in " +
        "docs/study-import.md) and the recording files it names. All or nothing: every problem is listed by " +
        "row and column and nothing is stored; the same zip again changes nothing. " +
        "Command line: gaitloop import study --manifest manifest.csv.",
    ),
    form,
    error,
    confirmBox,
    note,
    progress.el,
    result,
    list,
  );

  /**
   * @param {string} message
   * @param {HTMLElement | null} [control]  the field at fault: marked invalid and focused
   */
  function fail(message, control = null) {
    error.textContent = message;
    for (const c of [file, raters]) c.removeAttribute("aria-invalid");
    if (control) {
      control.setAttribute("aria-invalid", "true");
      control.focus();
    }
  }

  function ask() {
    fail("");
    const f = file.files?.[0];
    if (!f) return fail("Choose the study's zip file.", file);
    if (!/\.zip$/i.test(f.name))
      return fail(`${f.name} is not a .zip file; put manifest.csv and the recordings into a zip.`, file);
    if (f.size > MAX_BYTES)
      return fail(`${f.name} is larger than the server takes (${MAX_BYTES / 2 ** 20} MiB).`, file);
    const bad = badRaterItem(raters.value);
    if (bad) return fail(`Raters: "${bad}" is not NAME=USERNAME; write e.g. T1=anna.m, T2=ben.k.`, raters);
    chosen = f;
    question.textContent = `Import ${f.name} into the study database? Other users will see its subjects and ratings.`;
    confirmBox.hidden = false;
    yes.focus();
  }

  function cancel() {
    confirmBox.hidden = true;
    chosen = null;
    start.focus();
  }

  async function upload() {
    const f = chosen;
    confirmBox.hidden = true;
    if (!f) return;
    start.disabled = true;
    clear(result);
    note.textContent = `Uploading ${f.name} (${(f.size / 2 ** 20).toFixed(1)} MiB)…`;
    let imp;
    try {
      imp = await sendZip(
        f,
        raters.value
          .split(",")
          .map((p) => p.trim())
          .filter(Boolean)
          .join(","),
      );
    } catch (err) {
      note.textContent = "";
      start.disabled = false;
      fail(
        `${f.name} was not imported: ${describe(err)}`,
        err instanceof ApiError && err.field === "raters" ? raters : null,
      );
      return;
    }
    note.textContent = `Uploaded ${f.name}; import #${imp.id} is running.`;
    follow(imp);
  }

  function follow(imp) {
    stream?.close();
    if (imp.job) progress.update(imp.job);
    stream = new LiveStream(
      `/jobs/${imp.job.id}/events`,
      ["state", "job_progress"],
      (kind, job) => {
        progress.update(job);
        if (!done(job.status)) return;
        stream?.close();
        connectionBanner("import", false);
        finished(imp.id);
      },
      (status) =>
        connectionBanner("import", status === CONNECTION.lost, "Connection lost — reconnecting to the import job…"),
    );
  }

  async function finished(id) {
    start.disabled = false;
    note.textContent = "";
    let imp;
    try {
      imp = await api.get(`/study/imports/${id}`);
    } catch (err) {
      fail(`Import #${id} finished but could not be looked up: ${describe(err)}`);
      return;
    }
    show(imp);
    loadList();
  }

  function show(imp) {
    const line = outcome(imp);
    const refused = imp.status === "refused" || imp.status === "failed";
    if (refused) {
      fail(
        `${line}. ` +
          (imp.status === "failed"
            ? "Try again; if it fails again, tell the study's administrator."
            : "Correct the manifest or the files and import again."),
      );
    }
    // by row (problems of the whole file first); the server lists them by the check that found them
    const rows = [...(imp.problems || [])]
      .sort((a, b) => (a.row ?? 0) - (b.row ?? 0))
      .map((p) => [p.row ?? "–", p.column ?? "–", p.message]);
    const raterLine = Object.entries(imp.summary?.raters || {})
      .map(([name, user]) => `${name} → ${user}`)
      .join(", ");
    clear(
      result,
      refused ? null : h("p.import-outcome", { "data-testid": "import-outcome" }, `${line}.`),
      raterLine ? h("p.small.muted", `Raters: ${raterLine}.`) : null,
      rows.length
        ? h(
            "div.table-scroll",
            dataTable(
              "import-problems",
              `Problems in ${imp.filename} (row 1 is the header)`,
              ["Row", "Column", "Problem"],
              rows,
            ),
          )
        : null,
    );
  }

  async function loadList({ resume = false } = {}) {
    let imports;
    try {
      imports = await api.get("/study/imports?limit=20");
    } catch (err) {
      clear(list, h("p.small.muted", `Earlier imports could not be listed: ${describe(err)}`));
      return;
    }
    clear(
      list,
      imports.length
        ? h(
            "div.table-scroll",
            dataTable(
              "import-table",
              "Earlier imports, newest first",
              ["Import", "File", "Status", "When", "What"],
              imports.map((i) => [
                `#${i.id}`,
                i.filename,
                i.status,
                fmtTime(i.finished_at || i.created_at),
                outcome(i),
              ]),
            ),
          )
        : h("p.small.muted", "No study imported yet."),
    );
    // back on the page while the newest import still runs (a reload, another tab): follow it
    const latest = imports[0];
    if (resume && latest?.job && !done(latest.job.status) && !stream) {
      start.disabled = true;
      note.textContent = `Import #${latest.id} of ${latest.filename} is running.`;
      follow(latest);
    }
  }

  loadList({ resume: true });
  return {
    el,
    close() {
      stream?.close();
      connectionBanner("import", false);
    },
  };
}
