// @ts-check
// Researcher — evaluation Tables III–V (paper §V) for the active or a chosen model version's
// training data: POST /study/evaluate starts a job; its progress streams over the job's SSE
// (job_progress) into a progress bar, and the finished job's result fills the three tables.

import { api, describe } from "../api.js";
import { clear, field, h, stateBlock } from "../dom.js";
import { LiveStream, CONNECTION } from "../events.js";
import { busy, connectionBanner, toast } from "../ui.js";
import { jobProgress } from "../components/job-progress.js";
import { jobIsFinal } from "../meta.js";

/** @import { ViewContext } from "../app.js" */

// rows of Tables III–V: the rated phases and the seven settings in /meta's order, then overall
const phaseRows = (meta) => [...meta.phases.map((p) => [p.code, p.label]), ["overall", "Overall"]];
const settingRows = (meta) => meta.settings.map((s) => [s.key, s.label]);

const ms = (c, d = 2, scale = 1) =>
  c && c.mean !== null && c.mean !== undefined
    ? `${(c.mean * scale).toFixed(d)} ± ${((c.sd ?? 0) * scale).toFixed(d + 1)}`
    : "–";

function table(testid, label, head, rows) {
  return h(
    "table",
    { "data-testid": testid, "aria-label": label },
    h(
      "thead",
      h(
        "tr",
        head.map((t, j) => h(j ? "th.num" : "th", { scope: "col" }, t)),
      ),
    ),
    h(
      "tbody",
      rows.map((r) =>
        h(
          "tr",
          { class: r[0] === "Overall" || r[0] === "Overall accuracy" ? "highlight" : null },
          r.map((c, j) => h(j ? "td.num" : "th", j ? {} : { scope: "row" }, String(c))),
        ),
      ),
    ),
  );
}

export function table3Rows(t, meta) {
  return phaseRows(meta)
    .filter(([k]) => t[k])
    .map(([k, name]) => [name, ms(t[k]["31"]), ms(t[k]["32"]), ms(t[k]["21"])]);
}

export function table5Rows(t, meta) {
  const row = (key, name) => {
    const r = t[key] || {};
    return [name, ms(r.C1, 1), key === "none" ? "–" : ms(r.C2, 1), ms(r.C3, 1)];
  };
  const keys = Object.keys(t);
  const none = keys.find((k) => k === "none" || k === "no_adaptation");
  return [
    ...(none ? [row(none, "No adaptation")] : []),
    ...settingRows(meta)
      .filter(([k]) => t[k])
      .map(([k, n]) => row(k, n)),
    row("overall", "Overall accuracy"),
  ];
}

function results(box, result, meta) {
  const parts = [
    h(
      "p.small",
      { "data-testid": "eval-summary" },
      `Model v${result.model.version}: ${result.splits} random 80/20 splits (seed ${result.seed}) ` +
        `over ${result.n_rows} rating rows of ${result.n_conditions} conditions` +
        `${result.seconds ? `, ${Number(result.seconds).toFixed(1)} s` : ""}.`,
    ),
  ];
  for (const [lv, t] of Object.entries(result.table3 || {})) {
    parts.push(
      h("h3", `Table III — reward model, S = ${lv}${lv === "2" ? " (binary)" : ""}`),
      table(`table-iii-${lv}`, `Table III S=${lv}`, ["Gait phase", "Δr̄31", "Δr̄32", "Δr̄21"], table3Rows(t, meta)),
    );
  }
  const t4 = result.table4 || {};
  parts.push(
    h("h3", "Table IV — steady-state model error ē (fraction of range)"),
    table(
      "table-iv",
      "Table IV",
      ["Setting", "Error ē"],
      [
        ...settingRows(meta)
          .filter(([k]) => t4[k])
          .map(([k, n]) => [n, ms(t4[k], 4)]),
        ["Overall", ms(t4.overall, 4)],
      ],
    ),
  );
  for (const [lv, t] of Object.entries(result.table5 || {})) {
    parts.push(
      h("h3", `Table V — overall algorithm, S = ${lv} (in %)`),
      table(`table-v-${lv}`, `Table V S=${lv}`, ["Setting", "p C1", "p C2", "p C3"], table5Rows(t, meta)),
    );
  }
  clear(box, parts);
}

/**
 * @param {HTMLElement} root
 * @param {ViewContext} ctx
 */
export async function mount(root, ctx) {
  const modelSel = h("select", { id: "ev-model", name: "model_id" }, h("option", { value: "" }, "active model"));
  const splits = h("input", { id: "ev-splits", name: "splits", type: "number", min: 2, max: 1000, value: 20 });
  const seed = h("input", { id: "ev-seed", name: "seed", type: "number", min: 0, value: 0 });
  const levels = h(
    "select",
    { id: "ev-levels", name: "levels" },
    [
      ["3,2", "S = 3 and 2"],
      ["3", "S = 3"],
      ["2", "S = 2"],
    ].map(([v, t]) => h("option", { value: v }, t)),
  );
  const run = h("button.primary.big", { type: "submit", "data-testid": "eval-run" }, "Run evaluation");
  const error = h("p.form-error", { role: "alert" });
  const progress = jobProgress({ meta: ctx.meta });
  const box = h(
    "div",
    { "data-testid": "eval-results" },
    stateBlock(
      "empty",
      "No results yet",
      "Run the evaluation to fill Tables III–V. The paper used 500 splits; 20 give a first look in a minute or two.",
    ),
  );
  /** @type {LiveStream | null} */
  let stream = null;

  function follow(job) {
    stream?.close();
    progress.update(job);
    stream = new LiveStream(
      `/jobs/${job.id}/events`,
      ["state", "job_progress"],
      async (kind, d) => {
        progress.update(d);
        if (jobIsFinal(ctx.meta, d.status)) {
          stream?.close();
          connectionBanner("eval", false);
          if (d.status !== "succeeded") {
            clear(box, stateBlock("error", "The evaluation failed", d.error || ""));
            return;
          }
          const done = d.result ? d : await api.get(`/jobs/${job.id}`);
          results(box, done.result, ctx.meta);
          toast("Evaluation finished", "ok");
        }
      },
      (status) =>
        connectionBanner("eval", status === CONNECTION.lost, "Connection lost — reconnecting to the evaluation job…"),
    );
  }

  const form = h(
    "form.stack",
    {
      "aria-label": "Evaluation",
      onsubmit: async (e) => {
        e.preventDefault();
        error.textContent = "";
        const body = {
          splits: Number(splits.value),
          seed: Number(seed.value),
          levels: levels.value.split(",").map(Number),
        };
        if (modelSel.value) body.model_id = Number(modelSel.value);
        await busy(run, async () => {
          try {
            follow(await api.post("/study/evaluate", body));
          } catch (err) {
            error.textContent = describe(err);
          }
        });
      },
    },
    h(
      "div.row",
      field("Model version", modelSel),
      field("Splits K", splits),
      field("Seed", seed),
      field("Rating scales", levels),
    ),
    error,
    h("div.row", run),
    progress.el,
  );

  root.append(
    h(
      "section.card.stack",
      { "aria-labelledby": "eval-title" },
      h("h2", { id: "eval-title" }, "Evaluation (Tables III–V)"),
      h(
        "p.small.muted",
        "Cross-validation (paper §V) on the training data of the chosen model version, with its " +
          "hyperparameters: Table III reward-model classification Δr̄nm, Table IV steady-state error ē, " +
          "Table V the algorithm's cases against each subject's physiological settings. " +
          "Command line: gaitloop study evaluate --json.",
      ),
      form,
      box,
    ),
  );
  try {
    const models = (await api.get("/models")).filter((m) => m.status === "ready");
    for (const m of models)
      modelSel.append(h("option", { value: m.id }, `v${m.version}${m.active ? " (active)" : ""} · ${m.strategy}`));
  } catch (err) {
    error.textContent = describe(err);
  }
  return () => {
    stream?.close();
    connectionBanner("eval", false);
  };
}
