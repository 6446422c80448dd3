// @ts-check
// Researcher — study tables from the server (GET /study/table7, /study/agreement,
// /study/interrater): Table VII per subject and overall for all trials and per strategy, the
// ✓/✗/? answers per therapist and per setting, inter-rater agreement per phase; filters; replay
// of another model version; downloads (data package zip, JSON, printable HTML report) and the
// data package with signal files as an export job (POST /study/exports: progress bar over the
// job's SSE, then a download link; recent exports listed); importing a study collected elsewhere
// (components/study-import.js).

import { api, describe } from "../api.js";
import { clear, field, h, stateBlock } from "../dom.js";
import { fmtTime, jobIsFinal, strategyLabel } from "../meta.js";
import { LiveStream, CONNECTION } from "../events.js";
import { busy, connectionBanner, toast } from "../ui.js";
import { jobProgress } from "../components/job-progress.js";
import { studyImport } from "../components/study-import.js";

/** @import { ViewContext } from "../app.js" */

const pct = (v) => (v === null || v === undefined ? "–" : `${Math.round(v)} %`);
const num = (v, d = 1) => (v === null || v === undefined ? "–" : Number(v).toFixed(d));

function table(testid, head, rows, { overallLast = false, label = "" } = {}) {
  return h(
    "table",
    { "data-testid": testid, "aria-label": label || null },
    h(
      "thead",
      h(
        "tr",
        head.map((t, j) => h(j ? "th.num" : "th", { scope: "col" }, t)),
      ),
    ),
    h(
      "tbody",
      rows.map((r, i) =>
        h(
          "tr",
          { class: overallLast && i === rows.length - 1 ? "highlight" : null },
          r.map((c, j) => h(j ? "td.num" : "th", j ? {} : { scope: "row" }, String(c))),
        ),
      ),
    ),
  );
}

const T7_HEAD = [
  "Subject (body type)",
  "Trials",
  "APT",
  "Improved",
  "Not degraded",
  "Not reached",
  "APT (algorithm)",
  "✓",
  "✗",
  "?",
];

function t7Rows(t7, bodies) {
  const line = (label, r) => [
    label,
    r.trials,
    num(r.apt),
    pct(r.improved),
    pct(r.not_degraded),
    r.not_reached,
    num(r.apt_algorithm),
    r.agree,
    r.disagree,
    r.unsure,
  ];
  const rows = Object.entries(t7.subjects).map(([code, r]) => {
    const b = bodies[code];
    return line(b ? `${code} (${b.height_cm} cm, ${b.weight_kg} kg, ${b.sex})` : code, r);
  });
  rows.push(line("Overall", t7.overall));
  return rows;
}

function countRows(obj) {
  return Object.entries(obj).map(([k, c]) => [k, c.agree, c.disagree, c.unsure, c.no_response]);
}

/** Query string of the filter form (empty values left out; subjects comma-separated). */
export function filterQuery(values) {
  const q = new URLSearchParams();
  if (values.date_from) q.set("date_from", values.date_from);
  if (values.date_to) q.set("date_to", values.date_to);
  if (values.kind) q.set("kind", values.kind);
  for (const s of (values.subject || "")
    .split(",")
    .map((x) => x.trim())
    .filter(Boolean))
    q.append("subject", s);
  return q.toString();
}

/**
 * @param {HTMLElement} root
 * @param {ViewContext} ctx
 */
export async function mount(root, ctx) {
  const from = h("input", { type: "date", id: "st-from", name: "date_from" });
  const to = h("input", { type: "date", id: "st-to", name: "date_to" });
  const kind = h(
    "select",
    { id: "st-kind", name: "kind" },
    h("option", { value: "" }, "all sessions"),
    // the server's session kinds (GET /meta)
    ctx.meta.session_kinds.map((k) => h("option", { value: k.name }, k.label)),
  );
  const subject = h("input", { id: "st-subject", name: "subject", placeholder: "e.g. D-01, D-02" });
  const t7Box = h("div", { "data-testid": "study-table7" }, stateBlock("loading", "Loading Table VII…"));
  const agrBox = h("div", { "data-testid": "study-agreement" });
  const irBox = h("div", { "data-testid": "study-interrater" });
  const replayBox = h("div", { "data-testid": "study-replay" });
  const zip = h("a.button", { "data-testid": "download-zip", download: "gaitloop-study.zip" }, "Data package (zip)");
  const zipSignals = h(
    "button",
    {
      type: "button",
      "data-testid": "download-zip-signals",
      onclick: () => busy(zipSignals, startExport, "Export not started"),
    },
    "…with signal files",
  );
  const exportProgress = jobProgress({ meta: ctx.meta });
  const exportError = h("p.form-error", { role: "alert", "data-testid": "export-error" });
  const exportReady = h("div", { "data-testid": "export-ready" });
  const exportList = h("div", { "data-testid": "export-list" });
  /** @type {LiveStream | null} */
  let stream = null;
  const json = h("a.button", { "data-testid": "download-json", download: "gaitloop-study.json" }, "JSON");
  const report = h(
    "a.button",
    { "data-testid": "download-report", target: "_blank", rel: "noopener" },
    "Report (HTML, printable)",
  );
  const apply = h("button.primary", { type: "submit" }, "Apply filter");
  const form = h(
    "form.row",
    {
      "aria-label": "Filter",
      onsubmit: (e) => {
        e.preventDefault();
        busy(apply, load, "Not loaded");
      },
    },
    field("From", from),
    field("To", to),
    field("Sessions", kind),
    field("Subjects", subject),
    apply,
  );

  const modelSel = h("select", { id: "st-model", name: "model_id", "aria-label": "Model version to replay" });
  const replayBtn = h(
    "button",
    { type: "button", "data-testid": "replay-run", onclick: () => busy(replayBtn, replay, "Replay failed") },
    "Replay over logged trials",
  );

  const importer = studyImport({ meta: ctx.meta });
  root.append(
    h(
      "div.stack",
      h(
        "section.card.stack",
        { "aria-labelledby": "study-title" },
        h("h2", { id: "study-title" }, "Study: Table VII and agreement"),
        h(
          "p.small.muted",
          "Computed by the server from the logged, finished trials (paper §VI): adaptations per trial until " +
            "the therapist judged the gait physiological (APT), how often the sum of ratings improved or did not " +
            "degrade after an adaptation, and the ✓ / ✗ / ? answers to the recommendations. " +
            "Definitions: docs/research.md.",
        ),
        form,
        t7Box,
        h("h3", "Answers to the recommendations"),
        agrBox,
        h("h3", "Inter-rater agreement (ratings per phase)"),
        irBox,
        h("h3", "Downloads"),
        h("div.row", zip, zipSignals, json, report),
        h(
          "p.small.muted",
          "A Frictionless Data Package: tidy CSV tables with a schema (types, units, descriptions, code " +
            "lists) for each; pseudonymous codes only. With signal files the package is prepared on the server " +
            "(a minute or more for a large study): follow the progress here, then download it; it is kept for " +
            "7 days. Command line: gaitloop export --signals --out study.zip.",
        ),
        exportProgress.el,
        exportError,
        exportReady,
        exportList,
        h("h3", "Replay another model version"),
        h(
          "p.small.muted",
          "What the chosen version would have recommended at each logged step, how often that is the " +
            "recommendation made then, split by the therapists' answers to it.",
        ),
        h("div.row", field("Model", modelSel), replayBtn),
        replayBox,
      ),
      importer.el,
    ),
  );

  /** The filter form as a request body (empty values left out). */
  function filterBody() {
    const body = {};
    if (kind.value) body.kind = kind.value;
    if (from.value) body.date_from = from.value;
    if (to.value) body.date_to = to.value;
    const subjects = subject.value
      .split(",")
      .map((x) => x.trim())
      .filter(Boolean);
    if (subjects.length) body.subject = subjects;
    return body;
  }

  const mib = (n) => `${(n / 2 ** 20).toFixed(1)} MiB`;

  function exportLink(e, testid) {
    return h("a.button", { href: e.download, download: e.filename, "data-testid": testid }, `Download ${e.filename}`);
  }

  function exportFacts(e) {
    return (
      `${mib(e.size_bytes)} · ${e.n_signals ?? 0} signal files · SHA-256 ${e.sha256.slice(0, 12)}… · ` +
      `kept until ${fmtTime(e.expires_at)}`
    );
  }

  async function startExport() {
    exportError.textContent = "";
    clear(exportReady);
    let job;
    try {
      job = await api.post("/study/exports", { format: "zip", signals: true, ...filterBody() });
    } catch (err) {
      exportError.textContent = `The export could not be started: ${describe(err)}`;
      return;
    }
    followExport(job);
  }

  function followExport(job) {
    stream?.close();
    exportProgress.update(job);
    stream = new LiveStream(
      `/jobs/${job.id}/events`,
      ["state", "job_progress"],
      async (kind, d) => {
        exportProgress.update(d);
        if (!jobIsFinal(ctx.meta, d.status)) return;
        stream?.close();
        connectionBanner("export", false);
        if (d.status !== "succeeded") {
          exportError.textContent =
            `The export failed and nothing was stored. The server said: ${d.error || "no reason given"}. ` +
            "Try again; if it fails again, tell the study's administrator.";
          return;
        }
        try {
          const e = await api.get(`/study/exports/${job.export_id}`);
          clear(exportReady, h("p.row", exportLink(e, "download-export"), h("span.small.muted", exportFacts(e))));
          toast("The data package with signal files is ready", "ok");
          loadExports();
        } catch (err) {
          exportError.textContent = `The export finished but could not be looked up: ${describe(err)}`;
        }
      },
      (status) =>
        connectionBanner("export", status === CONNECTION.lost, "Connection lost — reconnecting to the export job…"),
    );
  }

  async function loadExports() {
    let list;
    try {
      list = (await api.get("/study/exports?limit=5")).filter((e) => e.status === "ready");
    } catch {
      return; // the list is a convenience; the buttons above still work
    }
    clear(
      exportList,
      list.length
        ? [
            h("h4", "Recent exports with signal files"),
            h(
              "ul.stack",
              list.map((e) =>
                h(
                  "li",
                  exportLink(e, `export-${e.id}`),
                  " ",
                  h(
                    "span.small.muted",
                    `requested ${fmtTime(e.created_at)} by ${e.created_by ?? "?"} · ${exportFacts(e)}`,
                  ),
                ),
              ),
            ),
          ]
        : [],
    );
  }

  function query() {
    return filterQuery({ date_from: from.value, date_to: to.value, kind: kind.value, subject: subject.value });
  }

  function links(q) {
    const sep = q ? `?${q}&` : "?";
    zip.href = `/api/v1/study/export${q ? `?${q}` : ""}`;
    json.href = `/api/v1/study/export${sep}format=json`;
    report.href = `/api/v1/study/report${q ? `?${q}` : ""}`;
  }

  async function load() {
    const q = query();
    links(q);
    const suffix = q ? `?${q}` : "";
    let t7;
    let agr;
    try {
      [t7, agr] = await Promise.all([api.get(`/study/table7${suffix}`), api.get(`/study/agreement${suffix}`)]);
    } catch (err) {
      clear(t7Box, stateBlock("error", "Study tables could not be loaded", describe(err)));
      return;
    }
    if (!t7.all) {
      clear(
        t7Box,
        stateBlock(
          "empty",
          "No finished trials yet",
          "Table VII fills in as clinicians finish live trials (or widen the filter).",
        ),
      );
    } else {
      const parts = [
        h(
          "p.small",
          `${t7.n_trials} finished trial${t7.n_trials === 1 ? "" : "s"}` +
            `${t7.skipped ? ` (${t7.skipped} without ratings left out)` : ""}.`,
        ),
        table("table-vii", T7_HEAD, t7Rows(t7.all, t7.bodies), {
          overallLast: true,
          label: "Table VII, all strategies",
        }),
      ];
      for (const [name, t] of Object.entries(t7.strategies)) {
        if (Object.keys(t7.strategies).length < 2) break;
        parts.push(
          h("h4", `Strategy: ${name} (${strategyLabel(ctx.meta, name)})`),
          table(`table-vii-${name}`, T7_HEAD, t7Rows(t, t7.bodies), { overallLast: true, label: `Table VII, ${name}` }),
        );
      }
      clear(t7Box, parts);
    }
    const head = ["", "✓ agree", "✗ disagree", "? unsure", "no answer"];
    const g = agr.all;
    clear(
      agrBox,
      Object.keys(g.by_setting).length
        ? h(
            "div.grid-2",
            table("agreement-therapist", ["Answered by", ...head.slice(1)], countRows(g.by_therapist), {
              label: "Answers per person (pseudonymous code)",
            }),
            table(
              "agreement-setting",
              ["Recommended setting", ...head.slice(1)],
              [
                ...countRows(g.by_setting),
                ["Overall", g.overall.agree, g.overall.disagree, g.overall.unsure, g.overall.no_response],
              ],
              { overallLast: true, label: "Answers per setting" },
            ),
          )
        : stateBlock("empty", "No recommendations answered yet"),
    );
    clear(irBox, stateBlock("loading", "Computing inter-rater agreement (bootstrap)…"));
    try {
      const ir = await api.get(`/study/interrater${suffix ? `${suffix}&` : "?"}n_boot=500`);
      if (!ir.pooled) {
        clear(irBox, stateBlock("empty", "No condition rated by two or more therapists"));
      } else {
        // a value with its interval never breaks; the list of pairs wraps (an imported study adds raters)
        const ci = (v, c) => `${num(v, 2)}\u00a0[${num(c[0], 2)},\u00a0${num(c[1], 2)}]`;
        const rows = [...Object.entries(ir.phases), ["All phases", ir.pooled]].map(([p, s]) => [
          p,
          s.n_units,
          ci(s.exact, s.exact_ci),
          s.pairs.map((x) => `${x.raters.join("–")}:\u00a0${ci(x.kappa, x.kappa_ci)}`).join("; "),
          ci(s.alpha, s.alpha_ci),
        ]);
        clear(
          irBox,
          h(
            "p.small.muted",
            `${ir.n_conditions} conditions rated by ≥ 2 of ${ir.raters.join(", ")}; ` +
              "95 % bootstrap intervals over conditions. κ: Cohen's weighted kappa (linear) per pair; " +
              "α: Krippendorff's alpha (ordinal), all raters.",
          ),
          table("interrater", ["Phase", "Units", "Exact agreement", "Weighted κ", "α (ordinal)"], rows, {
            overallLast: true,
            label: "Inter-rater agreement",
          }),
        );
      }
    } catch (err) {
      clear(irBox, stateBlock("error", "Inter-rater agreement could not be computed", describe(err)));
    }
  }

  async function replay() {
    if (!modelSel.value) return;
    clear(replayBox, stateBlock("loading", "Replaying…"));
    const body = { model_id: Number(modelSel.value), include_steps: false, ...filterBody() };
    try {
      const r = await api.post("/study/replay", body);
      if (!r.n_steps) {
        clear(replayBox, stateBlock("empty", "No logged steps with a measurement to replay"));
        return;
      }
      const rows = Object.entries(r.by_response).map(([k, v]) => [k, v.n, v.same, pct(v.same_pct)]);
      rows.push(["All steps", r.n_steps, r.same, pct(r.same_pct)]);
      clear(
        replayBox,
        h(
          "p",
          { "data-testid": "replay-summary" },
          `Model v${r.model.version} (${r.strategy}) over ${r.n_steps} logged steps of ${r.n_trials} trials: ` +
            `same recommendation as logged in ${pct(r.same_pct)}; it would have said stop ${r.would_stop}×.`,
        ),
        table("replay-table", ["Logged answer", "Steps", "Same", "Same %"], rows, {
          overallLast: true,
          label: "Replay by answer",
        }),
      );
    } catch (err) {
      clear(replayBox, stateBlock("error", "Replay failed", describe(err)));
    }
  }

  try {
    const models = (await api.get("/models")).filter((m) => m.status === "ready");
    clear(
      modelSel,
      models.map((m) => h("option", { value: m.id }, `v${m.version}${m.active ? " (active)" : ""} · ${m.strategy}`)),
    );
    replayBtn.disabled = !models.length;
  } catch {
    replayBtn.disabled = true;
  }
  await load();
  loadExports();
  return () => {
    stream?.close();
    importer.close();
    connectionBanner("export", false);
  };
}
