// Clinician — live trial: start a trial, then follow it live (#/trial/<id>): settings,
// the pushed recommendation with ✓ / ✗ / ?, apply, ratings after each adaptation, the Fig. 6
// timeline, live joint angles and the place of the 3D view. No page reload at any point.

import { api, describe, request, sendReliably } from "../api.js";
import { clear, field, h, stateBlock, uuid } from "../dom.js";
import { fmtTime, liveStrategies } from "../meta.js";
import { CONNECTION, LiveStream } from "../events.js";
import { busy, connectionBanner, toast, toastError } from "../ui.js";
import { padsHelp, ratingPads } from "../components/pads.js";
import { jointPlot } from "../components/plot.js";
import { recCard } from "../components/rec-card.js";
import { settingsEditor } from "../components/settings-editor.js";
import { settingsTable } from "../components/settings-table.js";
import { subjectForm } from "../components/subject-form.js";
import { timeline } from "../components/timeline.js";

export async function mount(root, ctx, params) {
  if (params[0]) return mountTrial(root, ctx, Number(params[0]));
  return mountStart(root, ctx);
}

// --- start a trial ------------------------------------------------------------------------------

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
    return;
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
    const device = h(
      "select",
      { id: "trial-device", name: "device" },
      h("option", { value: "virtual" }, "Virtual Lokomat"),
      h("option", { value: "external" }, "Robot adapter"),
    );
    const speedup = h(
      "select",
      { id: "trial-speedup", name: "speedup" },
      [
        [1, "real time"],
        [10, "10× faster"],
        [100, "100× faster"],
        [200, "200× faster"],
      ].map(([v, t]) => h("option", { value: v }, t)),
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
    const editorBox = h(
      "div",
      { hidden: true },
      h("p.small.muted", { "data-testid": "start-values-note" }, startNote()),
      editor.el,
    );
    const sync = () => {
      const own = mode.value === "settings";
      scenario.closest(".field").hidden = own;
      editorBox.hidden = !own;
      if (own) {
        rule.textContent =
          device.value === "virtual"
            ? "The virtual Lokomat walks the subject's simulated body at these settings."
            : "Set the robot to these settings; its adapter sends the samples to the server.";
      }
      const sc = meta.scenarios.find((s) => s.number === Number(scenario.value));
      if (!own && sc)
        rule.textContent = `Scenario ${sc.number}: ${sc.title}. Therapists' heuristic (Table VI): ${sc.rule.map((r) => `${meta.settings.find((s) => s.key === r.setting)?.label} ${r.direction > 0 ? "↑" : "↓"}`).join(", ")}`;
      speedup.closest(".field").hidden = device.value !== "virtual";
      if (device.value !== "virtual" && !own) {
        mode.value = "settings";
        sync();
      }
    };
    subject.addEventListener("change", () => {
      editor = settingsEditor(meta, current()?.physiological_settings || {}, { idPrefix: "init" });
      editorBox.firstChild.textContent = startNote();
      editorBox.replaceChildren(editorBox.firstChild, editor.el);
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
          if (device.value === "virtual") body.speedup = Number(speedup.value);
          if (strategy.value) body.strategy = strategy.value;
          go.disabled = true;
          try {
            const trial = await api.post("/trials", body);
            ctx.navigate(`#/trial/${trial.id}`);
          } catch (err) {
            error.textContent =
              err.code === "no_active_model"
                ? "No active model: a researcher must train and activate one first."
                : err.field === "strategy" && body.strategy === "forward"
                  ? "The active model version has no forward model: choose another strategy, or ask a researcher for a version trained with it."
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
        field("Scenario", scenario),
        field("Speed (virtual device)", speedup),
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
}

// --- a live trial -------------------------------------------------------------------------------

async function mountTrial(root, ctx, trialId) {
  const { meta } = ctx;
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
  const pending = {};
  const ratedLocally = {};
  let finishArmed = false;
  let saving = false; // ratings on their way: Save stays disabled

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
  embedViewer(viewer, trial.id);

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
          padsHelp(),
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

  function render() {
    const step = trial.steps[trial.steps.length - 1];
    const rec = step?.recommendation;
    const s = trial.subject || {};
    barText.textContent = `subject ${s.code} · model v${trial.model?.version ?? "?"} · ${trial.scenario ? `scenario ${trial.scenario}` : "own settings"} · ${trial.device}${trial.device === "virtual" && trial.speedup !== 1 ? ` ×${trial.speedup}` : ""} · step ${step?.index ?? 0}`;
    const finished = trial.state !== "running";
    finishBtn.hidden = finished;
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
      ? `Saved: sum ${step.ratings_sum} of 12${ratedLocally[idx] ? "" : " (by someone on this trial)"}.`
      : "";
    rateNote.textContent = finished
      ? `${savedText} The trial is ${trial.state}; ratings are closed.`.trim()
      : savedText || "Rate each phase, then save.";
    if (pads.step !== idx) {
      pads.step = idx;
      pads.set(ratedLocally[idx] || {});
    }
    // a finished trial's outcome is fixed: no more ratings (as no more answers or changes)
    pads.setDisabled(finished);
    saveRatings.disabled = finished || saving || !pads.complete();
  }

  function stepAt(i) {
    return trial.steps.find((s) => s.index === i);
  }

  // "No samples arriving" after this long without a sample while a step is being measured
  const NO_SAMPLES_S = meta.timing.no_samples_s;
  let lastSampleAt = Date.now();
  function silentFor() {
    const step = trial.steps[trial.steps.length - 1];
    if (trial.state !== "running" || !step || step.measured || step.recommendation) return null;
    const s = (Date.now() - lastSampleAt) / 1000;
    return s >= NO_SAMPLES_S ? s : null;
  }
  const silenceTimer = setInterval(() => {
    if (silentFor() !== null) render();
  }, 5000);

  function onEvent(kind, d) {
    if (kind === "measurement") {
      const wasSilent = silentFor() !== null;
      lastSampleAt = Date.now();
      if (wasSilent) render();
      return plot.push(d);
    }
    if (kind === "settings_applied") lastSampleAt = Date.now(); // a new walk: its own grace time
    if (kind === "state") {
      trial = d;
    } else if (kind === "measured") {
      const s = stepAt(d.step);
      if (s) s.measured = true;
    } else if (kind === "recommendation" || kind === "stop") {
      const s = stepAt(d.step);
      if (s) Object.assign(s, { recommendation: d.recommendation, algorithm_stop: Boolean(d.recommendation?.stop) });
    } else if (kind === "response_logged") {
      const s = stepAt(d.step);
      if (s) Object.assign(s, { response: d.answer, response_reason: d.reason, response_by: d.by });
    } else if (kind === "settings_applied") {
      const s = stepAt(d.step);
      if (s)
        Object.assign(s, { applied_settings: d.settings, applied_change: { source: d.source, changes: d.changes } });
      if (!stepAt(d.next_step)) {
        trial.steps.push({
          index: d.next_step,
          measured: false,
          recommendation: null,
          algorithm_stop: false,
          response: null,
          applied_settings: null,
          applied_change: null,
          ratings_sum: null,
          therapist_physiological: false,
        });
      }
      trial.current_settings = d.settings;
    } else if (kind === "ratings_logged") {
      const s = stepAt(d.step);
      if (s) s.ratings_sum = d.sum;
    } else if (kind === "physiological") {
      const s = stepAt(d.step);
      if (s) s.therapist_physiological = true;
    } else if (kind === "trial_finished") {
      Object.assign(trial, { state: d.state, outcome: d.outcome });
    } else if (kind === "measurement_failed") {
      toast(`Measurement at step ${d.step} was unusable (${d.reason}); measuring again.`, "error");
    } else if (kind === "recording_failed") {
      toast(
        `The signals of step ${d.step} could not be stored (${d.reason}). Its recommendation stands; the study data has no recording for this step.`,
        "error",
      );
      return undefined;
    } else {
      return undefined;
    }
    return render();
  }

  let wasLost = false;
  function onStatus(status) {
    const lost = status === CONNECTION.lost;
    pill.className = `pill ${trial.state !== "running" ? "pill-finished" : lost ? "pill-lost" : "pill-live"}`;
    pill.textContent =
      trial.state !== "running"
        ? trial.state
        : lost
          ? "reconnecting"
          : status === CONNECTION.live
            ? "live"
            : "connecting";
    connectionBanner(
      "trial",
      lost,
      "Connection lost — reconnecting… Your answers are kept and sent once the connection is back.",
    );
    if (status === CONNECTION.live && wasLost) {
      api.get(`/trials/${trialId}`).then(
        (t) => {
          trial = newest(t, trial);
          render();
        },
        () => {},
      );
    }
    wasLost = lost || (wasLost && status !== CONNECTION.live);
  }

  const stream = new LiveStream(
    `/trials/${trialId}/events`,
    meta.event_kinds.map((e) => e.kind),
    onEvent,
    onStatus,
  );
  render();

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
      const s = stepAt(index);
      if (s && pending[index]?.clientId === clientId)
        Object.assign(s, { response: ans, response_reason: reason || null });
    } catch (err) {
      toastError(err, "Answer not logged");
    } finally {
      if (pending[index]?.clientId === clientId) delete pending[index];
      render();
    }
  }

  async function apply(index, changed) {
    const btn = document.getElementById("apply-rec");
    await busy(
      btn,
      async () => {
        try {
          trial = await api.post(`/trials/${trialId}/steps/${index}/apply`, changed ? { settings: changed } : {});
        } catch (err) {
          if (err.code === "already_applied") {
            trial = await api.get(`/trials/${trialId}`);
          } else {
            throw err;
          }
        }
        plot.clear();
        render();
        toast("Applied: the robot walks the new settings", "ok");
      },
      "Not applied",
    );
  }

  async function rate() {
    const step = trial.steps[trial.steps.length - 1];
    const index = step.index;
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
      const s = stepAt(index);
      if (s) s.ratings_sum = out.ratings_sum;
      toast(`Ratings saved (sum ${out.ratings_sum})`, "ok");
    } catch (err) {
      toastError(err, "Ratings not saved");
    } finally {
      saving = false;
      render();
    }
  }

  // The strategy waits for the walk's ratings; without a therapist the clinician may ask
  // without them (audited; the recommendation then says so). The first answer wins.
  async function recommendUnrated(index) {
    try {
      await request("POST", `/trials/${trialId}/steps/${index}/recommend`);
      toast("Asked: the recommendation follows without this walk's ratings", "ok");
    } catch (err) {
      if (err.code === "already_recommended") return;
      toastError(err, "Not asked");
    }
  }

  async function physiological() {
    try {
      await request("POST", `/trials/${trialId}/physiological`);
      const s = trial.steps[trial.steps.length - 1];
      s.therapist_physiological = true;
      render();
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
    await busy(
      finishBtn,
      async () => {
        trial = await api.post(`/trials/${trialId}/finish`);
        render();
        onStatus(stream.status);
      },
      "Not finished",
    );
  }

  const onKey = (e) => {
    if (pads.keydown(e)) e.preventDefault();
    else if (e.key === "Enter" && !saveRatings.disabled && document.activeElement === document.body) rate();
  };
  document.addEventListener("keydown", onKey);
  window.gaitloop.trialStream = stream;
  return () => {
    stream.close();
    clearInterval(silenceTimer);
    document.removeEventListener("keydown", onKey);
    connectionBanner("trial", false);
    if (window.gaitloop.trialStream === stream) delete window.gaitloop.trialStream;
  };
}

/**
 * A trial fetched after a reconnect may be older than the events the stream delivered while the
 * request was under way (an answer logged just after the server read the trial): keep what cannot
 * go back — answers, ratings, the therapist's mark, applied settings, later steps, a finished state.
 */
export function newest(fresh, known) {
  const steps = fresh.steps.map((s) => {
    const k = known.steps.find((x) => x.index === s.index);
    if (!k) return s;
    const out = { ...s };
    if (!out.response && k.response)
      Object.assign(out, { response: k.response, response_reason: k.response_reason, response_by: k.response_by });
    if (
      (out.ratings_sum === null || out.ratings_sum === undefined) &&
      k.ratings_sum !== null &&
      k.ratings_sum !== undefined
    )
      out.ratings_sum = k.ratings_sum;
    if (!out.therapist_physiological && k.therapist_physiological) out.therapist_physiological = true;
    if (!out.measured && k.measured) out.measured = true;
    if (!out.recommendation && k.recommendation)
      Object.assign(out, { recommendation: k.recommendation, algorithm_stop: k.algorithm_stop });
    if (!out.applied_settings && k.applied_settings)
      Object.assign(out, { applied_settings: k.applied_settings, applied_change: k.applied_change });
    return out;
  });
  const later = known.steps.filter((k) => !steps.some((s) => s.index === k.index));
  const merged = { ...fresh, steps: [...steps, ...later].sort((a, b) => a.index - b.index) };
  if (later.length) merged.current_settings = known.current_settings;
  if (fresh.state === "running" && known.state !== "running")
    Object.assign(merged, { state: known.state, outcome: known.outcome });
  return merged;
}

// --- 3D view (viser, on its own port; GET /trials/{id}/viewer says where) -------------------------

/**
 * The viewer's page may take the keyboard focus by itself once it loads; the rating pads' keys
 * would then go to the 3D view. Focus may enter the frame only by the user: the pointer over
 * it, or Tab. Otherwise it goes back to where it was.
 */
function keepFocusFromFrame(frame) {
  let pointerIn = false;
  let tabbed = false;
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
    true,
  );
  document.addEventListener("focusin", (e) => {
    if (e.target !== frame) before = e.target;
  });
  window.addEventListener("blur", () => {
    setTimeout(() => {
      if (document.activeElement !== frame || pointerIn || tabbed || !frame.isConnected) return;
      if (before && before.isConnected) before.focus({ preventScroll: true });
      else {
        frame.blur();
        window.focus();
      }
    }, 0);
  });
}

async function embedViewer(box, trialId) {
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
    keepFocusFromFrame(frame);
  } catch (err) {
    clear(box);
    box.append(stateBlock("error", "3D view unavailable", describe(err)));
  }
}
