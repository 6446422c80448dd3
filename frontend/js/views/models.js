// @ts-check
// Researcher — model versions: hyperparameters, metrics, training-data snapshot; retrain as a
// job with a live progress bar (job SSE); activate the version new trials use.

import { api, describe } from "../api.js";
import { clear, field, h, stateBlock } from "../dom.js";
import { fmtTime, jobIsFinal, liveStrategies } from "../meta.js";
import { LiveStream, CONNECTION } from "../events.js";
import { busy, confirmInline, connectionBanner, toast } from "../ui.js";
import { jobProgress } from "../components/job-progress.js";

/** @import { ViewContext } from "../app.js" */

/**
 * The training hyperparameters the form offers (empty: the server's default); `options` makes
 * a choice of one.
 * @type {{ key: string, label: string, help: string, options?: [string, string][] }[]}
 */
const HYPER = [
  {
    key: "levels",
    label: "Rating levels S",
    help: "3 = ratings 1/2/3; 2 = good/bad (binary)",
    options: [
      ["", "default"],
      ["3", "3 levels"],
      ["2", "2 levels (binary)"],
    ],
  },
  { key: "l1_quadratic", label: "λ1 (‖W‖₁)", help: "L1 weight on the quadratic reward term" },
  { key: "l1_linear", label: "λ2 (‖w‖₁)", help: "L1 weight on the linear reward term" },
  { key: "l1_steady", label: "λ3 (‖M‖₁)", help: "L1 weight of the steady-state model" },
  { key: "alpha", label: "α (gain)", help: "gain of the control law, eq. (6)" },
  { key: "beta", label: "β (stop)", help: "stopping threshold" },
];

/** A value as short text: numbers rounded, lists and objects summarised. */
function show(v) {
  if (v === null || v === undefined) return "–";
  if (typeof v === "number") return Number.isInteger(v) ? String(v) : v.toPrecision(4).replace(/\.?0+$/, "");
  if (typeof v === "boolean") return v ? "yes" : "no";
  if (Array.isArray(v))
    return v.length <= 8 && v.every((x) => typeof x !== "object") ? v.map(show).join(", ") : `${v.length} items`;
  if (typeof v === "object")
    return (
      Object.entries(v)
        .slice(0, 6)
        .map(([k, x]) => `${k}: ${show(x)}`)
        .join(" · ") + (Object.keys(v).length > 6 ? " …" : "")
    );
  return String(v);
}

export function keyValues(obj, label) {
  const entries = Object.entries(obj || {});
  if (!entries.length) return h("p.muted", `No ${label}.`);
  return h(
    "dl.kv",
    { "aria-label": label },
    entries.flatMap(([k, v]) => [h("dt", k), h("dd", show(v))]),
  );
}

/**
 * @param {HTMLElement} root
 * @param {ViewContext} ctx
 */
export async function mount(root, ctx) {
  const listBox = h("div", stateBlock("loading", "Loading model versions…"));
  const detailBox = h(
    "div",
    stateBlock("empty", "Select a version", "Its hyperparameters, metrics and training data appear here."),
  );
  const progress = jobProgress({ meta: ctx.meta });
  /** @type {LiveStream | null} */
  let stream = null;
  /** @type {number | null} */
  let selected = null;
  /** @type {any[]} */
  let models = [];

  const fields = HYPER.map(({ key, label, help, options }) => {
    const input = options
      ? h(
          "select",
          { name: key, id: `hp-${key}` },
          options.map(([v, t]) => h("option", { value: v }, t)),
        )
      : h("input", { name: key, id: `hp-${key}`, type: "number", min: 0, step: "any", placeholder: "default" });
    return { key, input, el: field(label, input, help) };
  });
  // the strategies a live trial may run (from /meta), the default first and selected
  const strategy = h(
    "select",
    { id: "hp-strategy", name: "strategy" },
    liveStrategies(ctx.meta).map((s) => h("option", { value: s.name, selected: s.default }, `${s.name} — ${s.label}`)),
  );
  // the forward strategy's model and ensemble (docs/recommender.md): fitted anyway when the
  // version's strategy is forward; without it, trials on this version cannot use "forward"
  const forward = h("input", { type: "checkbox", id: "hp-forward", name: "forward" });
  const error = h("p.form-error", { role: "alert" });
  const trainBtn = h("button.primary.big", { type: "submit" }, "Retrain model");
  const form = h(
    "form.stack",
    {
      "aria-label": "Retrain",
      onsubmit: async (e) => {
        e.preventDefault();
        error.textContent = "";
        const body = { strategy: strategy.value };
        if (forward.checked) body.forward = true;
        for (const f of fields) if (f.input.value !== "") body[f.key] = Number(f.input.value);
        await busy(trainBtn, async () => {
          try {
            const job = await api.post("/models", body);
            follow(job);
          } catch (err) {
            error.textContent = describe(err);
          }
        });
      },
    },
    h(
      "div.form-grid",
      fields.map((f) => f.el),
      field("Strategy", strategy),
    ),
    h("label.row", forward, "Also fit the forward strategy (experimental; training takes longer)"),
    h("p.small.muted", "Empty fields take the documented defaults. Training uses all data-collection sessions."),
    error,
    h("div.row", trainBtn),
    progress.el,
  );

  root.append(
    h(
      "div.grid-2.models-grid",
      h(
        "div.stack",
        h(
          "section.card",
          { "aria-labelledby": "models-title" },
          h("h2", { id: "models-title" }, "Model versions"),
          listBox,
        ),
        h("section.card", { "aria-labelledby": "train-title" }, h("h2", { id: "train-title" }, "Retrain"), form),
      ),
      h(
        "section.card",
        { "aria-labelledby": "detail-title" },
        h("h2", { id: "detail-title" }, "Version details"),
        detailBox,
      ),
    ),
  );

  async function load() {
    try {
      models = await api.get("/models");
    } catch (err) {
      clear(
        listBox,
        stateBlock(
          "error",
          "Model versions could not be loaded",
          describe(err),
          h("button", { type: "button", onclick: load }, "Try again"),
        ),
      );
      return;
    }
    if (!models.length) {
      clear(
        listBox,
        stateBlock("empty", "No model yet", "Train the first version from the collected ratings with Retrain below."),
      );
      return;
    }
    clear(
      listBox,
      h(
        "table",
        { "data-testid": "models-table" },
        h(
          "thead",
          h(
            "tr",
            ["Version", "Status", "Strategy", "Created", "Mean train accuracy", h("span.sr-only", "Actions")].map((t) =>
              h("th", { scope: "col" }, t),
            ),
          ),
        ),
        h(
          "tbody",
          models.map((m) =>
            h(
              "tr",
              { class: selected === m.id ? "highlight" : null, dataset: { version: String(m.version) } },
              h("td", h("strong", `v${m.version}`), " ", m.active ? h("span.badge.badge-active", "active") : null),
              h("td", h(`span.badge.${m.status === "ready" ? "badge-muted" : "badge-failed"}`, m.status)),
              h("td", m.strategy),
              h("td.small", fmtTime(m.created_at)),
              h("td.small", keyMetric(m.metrics)),
              h(
                "td",
                h(
                  "div.row",
                  h(
                    "button",
                    { type: "button", onclick: () => showDetail(m.id), "aria-label": `Details of v${m.version}` },
                    "Details",
                  ),
                  !m.active && m.status === "ready"
                    ? h(
                        "button.primary",
                        {
                          type: "button",
                          "aria-label": `Activate v${m.version}`,
                          onclick: (e) => {
                            const button = e.currentTarget;
                            // every clinician's new trials use the active version: ask first
                            confirmInline(
                              button.closest("td"),
                              `Activate v${m.version}? Every new trial, of every clinician, uses it from now on; ` +
                                "running trials keep theirs.",
                              `Activate v${m.version} now`,
                              () => activate(button, m),
                            );
                          },
                        },
                        "Activate",
                      )
                    : null,
                ),
              ),
            ),
          ),
        ),
      ),
    );
  }

  /** The mean of the training accuracies over phases (or the first number found). */
  function keyMetric(metrics) {
    if (!metrics) return "–";
    /** @type {number[]} */
    const acc = [];
    /** @type {[string, number] | null} */
    let first = null;
    const walk = (o) => {
      for (const [k, v] of Object.entries(o || {})) {
        if (typeof v === "number") {
          if (/accuracy/.test(k)) acc.push(v);
          first ??= [k, v];
        } else if (v && typeof v === "object" && !Array.isArray(v)) walk(v);
      }
    };
    walk(metrics);
    if (acc.length) return `accuracy ${show(acc.reduce((a, b) => a + b, 0) / acc.length)}`;
    return first ? `${first[0]} ${show(first[1])}` : "–";
  }

  async function showDetail(id) {
    selected = id;
    load();
    clear(detailBox, stateBlock("loading", "Loading…"));
    try {
      const m = await api.get(`/models/${id}`);
      clear(
        detailBox,
        h("h3", `Version ${m.version} `, m.active ? h("span.badge.badge-active", "active") : null),
        h(
          "p.small.muted",
          `${m.strategy} · created ${fmtTime(m.created_at)}` +
            (m.activated_at ? ` · activated ${fmtTime(m.activated_at)}` : ""),
        ),
        m.error ? h("p.form-error", m.error) : null,
        h(
          "p.small",
          { "data-testid": "forward-fitted" },
          m.parameters?.forward
            ? "Forward strategy: fitted (clinicians can choose it for a trial)."
            : "Forward strategy: not fitted (trials on this version cannot use it).",
        ),
        h("h3", "Hyperparameters"),
        keyValues(m.hyperparameters, "hyperparameters"),
        h("h3", "Metrics"),
        keyValues(m.metrics, "metrics"),
        h("h3", "Training-data snapshot"),
        keyValues(m.training_snapshot, "training-data snapshot"),
      );
    } catch (err) {
      clear(detailBox, stateBlock("error", "The version could not be loaded", describe(err)));
    }
  }

  async function activate(button, m) {
    await busy(
      button,
      async () => {
        await api.post(`/models/${m.id}/activate`);
        toast(`v${m.version} is active: new trials use it`, "ok");
        await load();
      },
      "Not activated",
    );
  }

  function follow(job) {
    stream?.close();
    progress.update(job);
    stream = new LiveStream(
      `/jobs/${job.id}/events`,
      ["state", "job_progress", "model_ready"],
      (kind, d) => {
        if (kind === "model_ready") {
          toast(`Model v${d.version} is ready`, "ok");
          load();
          return;
        }
        progress.update(d);
        if (jobIsFinal(ctx.meta, d.status)) {
          stream?.close();
          connectionBanner("job", false);
          load();
        }
      },
      (status) =>
        connectionBanner("job", status === CONNECTION.lost, "Connection lost — reconnecting to the training job…"),
    );
  }

  await load();
  return () => {
    stream?.close();
    connectionBanner("job", false);
  };
}
