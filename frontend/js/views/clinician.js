// @ts-check
// Clinician — live trial: start a trial, then follow it live (#/trial/<id>): settings,
// the pushed recommendation with ✓ / ✗ / ?, apply, ratings after each adaptation, the Fig. 6
// timeline, live joint angles and the place of the 3D view. No page reload at any point.

import { ApiError, api, describe, request, sendReliably } from "../api.js";
import { clear, field, h, stateBlock, uuid } from "../dom.js";
import { fmtTime, liveStrategies, ratingsSumRange, specOf, virtualSpeedups } from "../meta.js";
import { CONNECTION, LiveStream } from "../events.js";
import { applyEvent } from "../trial.js";
import { busy, connectionBanner, hooks, toast, toastError } from "../ui.js";
import { padsHelp, ratingPads } from "../components/pads.js";
import { jointPlot } from "../components/plot.js";
import { recCard } from "../components/rec-card.js";
import { settingsEditor } from "../components/settings-editor.js";
import { settingsTable } from "../components/settings-table.js";
import { subjectForm } from "../components/subject-form.js";
import { timeline } from "../components/timeline.js";

/** @import { ViewContext } from "../app.js" */
/** @import { PadValues } from "../components/pads.js" */
/** @import { PendingAnswers } from "../components/rec-card.js" */
/** @import { Trial } from "../trial.js" */

/**
 * @param {HTMLElement} root
 * @param {ViewContext} ctx
 * @param {string[]} params
 */
export async function mount(root, ctx, params) {
  if (params[0]) return mountTrial(root, ctx, Number(params[0]));
  return mountStart(root, ctx);
}

// --- start a trial ------------------------------------------------------------------------------

/**
 * @param {HTMLElement} root
 * @param {ViewContext} ctx
 * @returns {Promise<null>}
 */
async function mountStart(root, ctx) {
  const { meta } = ctx;
  const listBox = h("div", stateBlock("loading", "Loading trials…"));
  const formBox = h("div", stateBlock("loading", "Loading subjects…"));
  root.append(
    h(
      "div.grid-2",
      h(
        "section.card",
        { "aria-labelledby": "start-title" },
        h("h2", { id: "start-title" }, "Start a live trial"),
        formBox,
      ),
      h(
        "section.card",
        { "aria-labelledby": "recent-title" },
        h("h2", { id: "recent-title" }, "Recent trials"),
        listBox,
      ),
    ),
  );

  api.get("/trials?limit=15").then(
    (trials) => {
      if (!trials.length)
        return clear(
          listBox,
          stateBlock("empty", "No trials yet", "Started trials appear here; running ones can be reopened."),
        );
      clear(
        listBox,
        h(
          "table",
          h(
            "thead",
            h(
              "tr",
              ["Trial", "Subject", "Scenario", "State", "Started", h("span.sr-only", "Open")].map((t) =>
                h("th", { scope: "col" }, t),
              ),
            ),
          ),
          h(
            "tbody",
            trials.map((t) =>
              h(
                "tr",
                h("td", `#${t.id}`),
                h("td", t.subject),
                h("td", t.scenario ?? "own"),
                h("td", t.state),
                h("td.small", fmtTime(t.started_at)),
                h(
                  "td",
                  h(
                    "a.button",
                    {
                      href: `#/trial/${t.id}`,
                      "aria-label": `${t.state === "running" ? "Open" : "Review"} trial ${t.id}`,
                    },
                    t.state === "running" ? "Open" : "Review",
                  ),
                ),
              ),
            ),
          ),
        ),
      );
    },
    (err) => clear(listBox, stateBlock("error", "Trials could not be loaded", describe(err))),
  );

  let subjects;
  try {
    subjects = await api.get("/subjects");
  } catch (err) {
    clear(formBox, stateBlock("error", "Subjects could not be loaded", describe(err)));
    return null;
  }
  renderForm();

  function renderForm(selectedId = null) {
    if (!subjects.length) {
      clear(
        formBox,
        stateBlock("empty", "No subjects yet", "Register the subject with a pseudonymous code first."),
        subjectForm(meta, { onCreated }),
      );
      return;
    }
    const subject = h(
      "select",
      { id: "trial-subject", name: "subject", required: true },
      subjects.map((s) =>
        h("option", { value: s.id, selected: s.id === selectedId }, `${s.code} · ${s.height_cm} cm, ${s.weight_kg} kg`),
      ),
    );
    const mode = h(
      "select",
      { id: "trial-mode", name: "mode" },
      h("option", { value: "scenario" }, "Table VI scenario"),
      h("option", { value: "settings" }, "Own initial settings"),
    );
    const scenario = h(
      "select",
      { id: "trial-scenario", name: "scenario" },
      meta.scenarios.map((s) => h("option", { value: s.number }, `${s.number}: ${s.title}`)),
    );
    // the server's devices and the virtual device's speed-ups (GET /meta)
    const device = h(
      "select",
      { id: "trial-device", name: "device" },
      meta.devices.map((d) => h("option", { value: d.name }, d.label)),
    );
    const speedupsOf = () => meta.devices.find((d) => d.name === device.value)?.speedups || null;
    const speedup = h(
      "select",
      { id: "trial-speedup", name: "speedup" },
      virtualSpeedups(meta).map((v) => h("option", { value: v }, v === 1 ? "real time" : `${v}× faster`)),
    );
    const strategy = h(
      "select",
      { id: "trial-strategy", name: "strategy" },
      h("option", { value: "" }, "the model version's default"),
      liveStrategies(meta).map((st) =>
        h("option", { value: st.name }, st.default ? `${st.label} (recommended)` : st.label),
      ),
    );
    const rule = h("p.small.muted");
    const current = () => subjects.find((s) => s.id === Number(subject.value));
    let editor = settingsEditor(meta, current()?.physiological_settings || {}, { idPrefix: "init" });
    const startNote = () =>
      current()?.physiological_settings
        ? "Starting values: the subject's IPG."
        : "Starting values: the middle of each device range (this subject's IPG is not recorded).";
    const startValues = h("p.small.muted", { "data-testid": "start-values-note" }, startNote());
    const editorBox = h("div", { hidden: true }, startValues, editor.el);
    const scenarioField = field("Scenario", scenario);
    const speedupField = field("Speed (virtual device)", speedup);
    const sync = () => {
      const own = mode.value === "settings";
      scenarioField.hidden = own;
      editorBox.hidden = !own;
      if (own) {
        rule.textContent =
          device.value === "virtual"
            ? "The virtual Lokomat walks the subject's simulated body at these settings."
            : "Set the robot to these settings; its adapter sends the samples to the server.";
      }
      const sc = meta.scenarios.find((s) => s.number === Number(scenario.value));
      if (!own && sc) {
        const heuristic = sc.rule.map((r) => `${specOf(meta, r.setting)?.label} ${r.direction > 0 ? "↑" : "↓"}`);
        rule.textContent =
          `Scenario ${sc.number}: ${sc.title}. ` + `Therapists' heuristic (Table VI): ${heuristic.join(", ")}`;
      }
      speedupField.hidden = !speedupsOf();
      if (device.value !== "virtual" && !own) {
        mode.value = "settings";
        sync();
      }
    };
    subject.addEventListener("change", () => {
      editor = settingsEditor(meta, current()?.physiological_settings || {}, { idPrefix: "init" });
      startValues.textContent = startNote();
      editorBox.replaceChildren(startValues, editor.el);
    });
    for (const c of [mode, scenario, device]) c.addEventListener("change", sync);
    const error = h("p.form-error", { role: "alert" });
    const go = h("button.primary.big", { type: "submit" }, "Start trial");
    const form = h(
      "form.stack",
      {
        "aria-label": "Start a live trial",
        onsubmit: async (e) => {
          e.preventDefault();
          error.textContent = "";
          const body = { subject_id: Number(subject.value), device: device.value };
          if (mode.value === "scenario") body.scenario = Number(scenario.value);
          else body.initial_settings = editor.values();
          if (speedupsOf()) body.speedup = Number(speedup.value);
          if (strategy.value) body.strategy = strategy.value;
          go.disabled = true;
          try {
            const trial = await api.post("/trials", body);
            ctx.navigate(`#/trial/${trial.id}`);
          } catch (err) {
            const about = err instanceof ApiError ? err : null;
            error.textContent =
              about?.code === "no_active_model"
                ? "No active model: a researcher must train and activate one first."
                : about?.field === "strategy" && body.strategy
                  ? `The active model version has no ${body.strategy} model: choose another strategy, ` +
                    "or ask a researcher for a version trained with it."
                  : describe(err);
          } finally {
            go.disabled = false;
          }
        },
      },
      h(
        "div.form-grid",
        field("Subject", subject),
        field("Device", device),
        field("Start from", mode),
        scenarioField,
        speedupField,
        field("Strategy", strategy),
      ),
      rule,
      editorBox,
      error,
      h(
        "div.row",
        go,
        h(
          "button",
          {
            type: "button",
            onclick: () => clear(formBox, subjectForm(meta, { onCreated, onCancel: () => renderForm() })),
          },
          "New subject…",
        ),
      ),
    );
    clear(formBox, form);
    sync();
  }

  function onCreated(s) {
    subjects.unshift(s);
    toast(`Subject ${s.code} registered`, "ok");
    renderForm(s.id);
  }
  return null;
}

// --- a live trial -------------------------------------------------------------------------------

/**
 * @param {HTMLElement} root
 * @param {ViewContext} ctx
 * @param {number} trialId
 * @returns {Promise<(() => void) | null>}
 */
async function mountTrial(root, ctx, trialId) {
  const { meta } = ctx;
  /** @type {Trial} the server's state of the trial: changed only by its stream (trial.js) */
  let trial;
  try {
    trial = await api.get(`/trials/${trialId}`);
  } catch (err) {
    root.append(
      stateBlock(
        "error",
        `Trial ${trialId} could not be opened`,
        describe(err),
        h("a.button", { href: "#/trial" }, "Back to trials"),
      ),
    );
    return null;
  }
  /** @type {PendingAnswers} answers on their way to the server */
  const pending = {};
  /** @type {Record<number, PadValues>} the ratings saved from this page, by step */
  const ratedLocally = {};
  let padsStep = -1; // the step the pads show
  let finishArmed = false;
  let saving = false; // ratings on their way: Save stays disabled
  /** leaves with the view: the 3D view's focus guard */
  const gone = new AbortController();

  const pill = h("span.pill", { "data-testid": "live-pill" });
  const finishBtn = h("button.danger", { type: "button", onclick: () => finish() }, "Finish trial");
  const barText = h("span");
  const bar = h(
    "div.trial-bar",
    h("span.title", `Trial ${trial.id}`),
    barText,
    h("span.spacer"),
    pill,
    finishBtn,
    h("a.button", { href: "#/trial" }, "All trials"),
  );

  const settings = settingsTable(meta);
  const card = recCard(meta, {
    onAnswer: answer,
    onApply: (i) => apply(i, null),
    onApplyOther: (i, s) => apply(i, s),
    onPhysiological: physiological,
    onRecommendUnrated: recommendUnrated,
  });
  const rateTitle = h("h2", { id: "rate-title" }, "Rate now");
  const rateNote = h("p.small.muted", { "aria-live": "polite" });
  const saveRatings = h(
    "button.primary.big",
    { type: "button", disabled: true, onclick: () => rate() },
    "Save ratings",
  );
  const pads = ratingPads(meta, {
    idPrefix: "tpad",
    compact: true,
    onChange: () => {
      saveRatings.disabled = trial.state !== "running" || saving || !pads.complete();
    },
  });
  const tl = timeline(meta);
  const plot = jointPlot(meta, { emptyDetail: "The plot starts with the first samples of the walking subject." });
  const viewer = h(
    "section.card.viewer-3d",
    { id: "viewer-3d", "aria-label": "3D view", dataset: { trialId: String(trial.id) } },
    stateBlock("loading", "3D view", "Connecting to the 3D viewer…"),
  );
  embedViewer(viewer, trial.id, gone.signal);
  const [, bestSum] = ratingsSumRange(meta);

  root.append(
    bar,
    h(
      "div.trial-grid",
      h(
        "section.card",
        { "aria-labelledby": "settings-title" },
        h("h2", { id: "settings-title" }, "Settings"),
        settings.el,
      ),
      h(
        "div.stack",
        card.el,
        h(
          "section.card",
          { "aria-labelledby": "rate-title" },
          rateTitle,
          pads.el,
          h("div.row", saveRatings, rateNote),
          padsHelp(meta),
        ),
      ),
    ),
    h(
      "div.bottom-grid",
      h(
        "section.card.timeline-card",
        { "aria-labelledby": "tl-title" },
        h("h2", { id: "tl-title" }, "Timeline"),
        tl.el,
      ),
      h(
        "section.card",
        { "aria-labelledby": "plot-title" },
        h("h2", { id: "plot-title" }, "Joint angles (live)"),
        plot.el,
      ),
      viewer,
    ),
  );

  const currentStep = () => trial.steps[trial.steps.length - 1];

  function render() {
    const step = currentStep();
    const rec = step?.recommendation;
    const s = trial.subject || {};
    const speed = trial.device === "virtual" && trial.speedup !== 1 ? ` ×${trial.speedup}` : "";
    barText.textContent =
      `subject ${s.code} · model v${trial.model?.version ?? "?"} · ` +
      `${trial.scenario ? `scenario ${trial.scenario}` : "own settings"} · ${trial.device}${speed} · ` +
      `step ${step?.index ?? 0}`;
    const finished = trial.state !== "running";
    finishBtn.hidden = finished;
    paintPill();
    settings.update(trial.current_settings, {
      marked: rec && !rec.stop && !finished ? rec.setting : null,
      bounds: s.safety_bounds,
      fixedValues: trial.fixed_settings,
    });
    card.update(trial, pending, silentFor());
    tl.render(trial);
    const idx = step?.index ?? 0;
    rateTitle.textContent = `Rate now — the gait at step ${idx}`;
    const saved = step?.ratings_sum !== null && step?.ratings_sum !== undefined;
    const savedText = saved
      ? `Saved: sum ${step.ratings_sum} of ${bestSum}${ratedLocally[idx] ? "" : " (by someone on this trial)"}.`
      : "";
    rateNote.textContent = finished
      ? `${savedText} The trial is ${trial.state}; ratings are closed.`.trim()
      : savedText || "Rate each phase, then save.";
    if (padsStep !== idx) {
      padsStep = idx;
      pads.set(ratedLocally[idx] || {});
    }
    // a finished trial's outcome is fixed: no more ratings (as no more answers or changes)
    pads.setDisabled(finished);
    saveRatings.disabled = finished || saving || !pads.complete();
  }

  // "No samples arriving" after this long without a sample while a step is being measured
  const NO_SAMPLES_S = meta.timing.no_samples_s;
  let lastSampleAt = Date.now();
  function silentFor() {
    const step = currentStep();
    if (trial.state !== "running" || !step || step.measured || step.recommendation) return null;
    const s = (Date.now() - lastSampleAt) / 1000;
    return s >= NO_SAMPLES_S ? s : null;
  }
  const silenceTimer = setInterval(() => {
    if (silentFor() !== null) render();
  }, 5000);

  const persisted = new Set(meta.event_kinds.filter((e) => e.persisted).map((e) => e.kind));

  /**
   * @param {string} kind
   * @param {any} d
   */
  function onEvent(kind, d) {
    if (kind === "measurement") {
      const wasSilent = silentFor() !== null;
      lastSampleAt = Date.now();
      if (wasSilent) render();
      plot.push(d);
      return;
    }
    if (kind === "measurement_failed") {
      toast(`Measurement at step ${d.step} was unusable (${d.reason}); measuring again.`, "error");
    } else if (kind === "recording_failed") {
      toast(
        `The signals of step ${d.step} could not be stored (${d.reason}). Its recommendation stands; ` +
          "the study data has no recording for this step.",
        "error",
      );
    } else if (kind === "settings_applied") {
      lastSampleAt = Date.now(); // a new walk: its own grace time
    }
    if (kind === "state") {
      trial = d; // the whole state, at the start of every connection
    } else if (persisted.has(kind)) {
      const next = applyEvent(trial, kind, d);
      if (!next) {
        // not a trivial update of what the view has (a step it lacks, a kind it does not know):
        // the stream starts over with the server's state instead of a merge by hand
        stream.resync();
        return;
      }
      trial = next;
    } else {
      return; // an ephemeral kind without a place on this page
    }
    render();
  }

  /** @type {string | null} the stream's connection (CONNECTION) */
  let link = null;
  function paintPill() {
    const status = link;
    const lost = status === CONNECTION.lost;
    const finished = trial.state !== "running";
    pill.className = `pill ${finished ? "pill-finished" : lost ? "pill-lost" : "pill-live"}`;
    pill.textContent = finished
      ? trial.state
      : lost
        ? "reconnecting"
        : status === CONNECTION.live
          ? "live"
          : "connecting";
  }

  /** @param {string} status */
  function onStatus(status) {
    link = status;
    paintPill();
    connectionBanner(
      "trial",
      status === CONNECTION.lost,
      "Connection lost — reconnecting… Your answers are kept and sent once the connection is back.",
    );
  }

  // without resume: every connection, a reconnect too, starts with the trial's `state`
  const stream = new LiveStream(
    `/trials/${trialId}/events`,
    meta.event_kinds.map((e) => e.kind),
    onEvent,
    onStatus,
    { resume: false },
  );
  render();

  // The actions below change the trial on the server; what they changed comes back on the
  // stream (the server's events), so none of them edits `trial` itself.

  /**
   * @param {number} index
   * @param {string} ans
   * @param {string} reason
   */
  async function answer(index, ans, reason) {
    const p = pending[index];
    if (p && p.answer === ans) return;
    const clientId = uuid();
    pending[index] = { answer: ans, clientId, retrying: false };
    render();
    try {
      await sendReliably(
        "POST",
        `/trials/${trialId}/steps/${index}/response`,
        { answer: ans, reason: reason || null, client_id: clientId },
        {
          onRetry: () => {
            if (pending[index]?.clientId === clientId) {
              pending[index].retrying = true;
              render();
            }
          },
        },
      );
    } catch (err) {
      toastError(err, "Answer not logged");
    } finally {
      if (pending[index]?.clientId === clientId) delete pending[index];
      render();
    }
  }

  /**
   * @param {number} index
   * @param {Record<string, number> | null} changed  other settings than the recommendation's
   */
  async function apply(index, changed) {
    const btn = /** @type {HTMLButtonElement} */ (document.getElementById("apply-rec"));
    await busy(
      btn,
      async () => {
        try {
          await api.post(`/trials/${trialId}/steps/${index}/apply`, changed ? { settings: changed } : {});
        } catch (err) {
          // applied already (by someone else on this trial): the stream brings it
          if (!(err instanceof ApiError && err.code === "already_applied")) throw err;
        }
        plot.clear();
        render();
        toast("Applied: the robot walks the new settings", "ok");
      },
      "Not applied",
    );
  }

  async function rate() {
    const index = currentStep().index;
    const values = { ...pads.values };
    saveRatings.disabled = true;
    saving = true;
    try {
      const out = await sendReliably("POST", `/trials/${trialId}/steps/${index}/ratings`, values, {
        onRetry: () => {
          rateNote.textContent = "Not saved yet: kept and sent once the connection is back.";
        },
      });
      ratedLocally[index] = values;
      toast(`Ratings saved (sum ${out.ratings_sum})`, "ok");
    } catch (err) {
      toastError(err, "Ratings not saved");
    } finally {
      saving = false;
      render();
    }
  }

  /**
   * The strategy waits for the walk's ratings; without a therapist the clinician may ask
   * without them (audited; the recommendation then says so). The first answer wins.
   * @param {number} index
   */
  async function recommendUnrated(index) {
    try {
      await request("POST", `/trials/${trialId}/steps/${index}/recommend`);
      toast("Asked: the recommendation follows without this walk's ratings", "ok");
    } catch (err) {
      if (err instanceof ApiError && err.code === "already_recommended") return;
      toastError(err, "Not asked");
    }
  }

  async function physiological() {
    try {
      await request("POST", `/trials/${trialId}/physiological`);
      toast("Marked: physiological gait reached (therapist)", "ok");
    } catch (err) {
      toastError(err, "Not marked");
    }
  }

  async function finish() {
    if (!finishArmed) {
      finishArmed = true;
      finishBtn.textContent = "Confirm: finish trial";
      setTimeout(() => {
        finishArmed = false;
        finishBtn.textContent = "Finish trial";
      }, 5000);
      return;
    }
    await busy(finishBtn, () => api.post(`/trials/${trialId}/finish`), "Not finished");
  }

  /** @param {KeyboardEvent} e */
  const onKey = (e) => {
    if (pads.keydown(e)) e.preventDefault();
    else if (e.key === "Enter" && !saveRatings.disabled && document.activeElement === document.body) rate();
  };
  document.addEventListener("keydown", onKey);
  hooks.trialStream = stream;
  return () => {
    stream.close();
    gone.abort();
    clearInterval(silenceTimer);
    document.removeEventListener("keydown", onKey);
    connectionBanner("trial", false);
    if (hooks.trialStream === stream) delete hooks.trialStream;
  };
}

// --- 3D view (viser, on its own port; GET /trials/{id}/viewer says where) -------------------------

/**
 * The viewer's page may take the keyboard focus by itself once it loads; the rating pads' keys
 * would then go to the 3D view. Focus may enter the frame only by the user: the pointer over
 * it, or Tab. Otherwise it goes back to where it was.
 * @param {HTMLIFrameElement} frame
 * @param {AbortSignal} signal  removes the listeners (the view goes away)
 */
function keepFocusFromFrame(frame, signal) {
  let pointerIn = false;
  let tabbed = false;
  /** @type {HTMLElement | null} */
  let before = null;
  frame.addEventListener("pointerenter", () => {
    pointerIn = true;
  });
  frame.addEventListener("pointerleave", () => {
    pointerIn = false;
  });
  document.addEventListener(
    "keydown",
    (e) => {
      tabbed = e.key === "Tab";
    },
    { capture: true, signal },
  );
  document.addEventListener(
    "focusin",
    (e) => {
      if (e.target !== frame && e.target instanceof HTMLElement) before = e.target;
    },
    { signal },
  );
  window.addEventListener(
    "blur",
    () => {
      setTimeout(() => {
        if (document.activeElement !== frame || pointerIn || tabbed || !frame.isConnected) return;
        if (before && before.isConnected) before.focus({ preventScroll: true });
        else {
          frame.blur();
          window.focus();
        }
      }, 0);
    },
    { signal },
  );
}

/**
 * @param {HTMLElement} box  where the viewer goes
 * @param {number} trialId
 * @param {AbortSignal} signal  the view goes away
 */
async function embedViewer(box, trialId, signal) {
  try {
    const info = await api.get(`/trials/${trialId}/viewer`);
    clear(box);
    if (!info.enabled) {
      box.append(
        stateBlock("empty", "3D view", "The 3D viewer is not running beside this app (GAITLOOP_VIEWER_ENABLED)."),
      );
      return;
    }
    const frame = h("iframe.viewer-frame", {
      src: info.url,
      title: "3D view of the orthosis legs, the expected effect and the reward landscape",
      loading: "lazy",
    });
    box.append(frame);
    keepFocusFromFrame(frame, signal);
  } catch (err) {
    clear(box);
    box.append(stateBlock("error", "3D view unavailable", describe(err)));
  }
}
