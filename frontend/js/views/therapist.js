// @ts-check
// Therapist — data collection (paper Appendix, Table VIII; optional multi_deviation protocol): pick
// or register a subject, start a session of 32 sets relative to the subject's IPG, and rate each
// set's four phases after the transient. Routes: #/collect, #/collect/subject/<id>,
// #/collect/session/<id>.

import { api, describe, sendReliably } from "../api.js";
import { clear, h, stateBlock, typingIn } from "../dom.js";
import { fmtDelta, fmtTime, protocolOf, specOf, virtualSpeedups } from "../meta.js";
import { confirmInline, toast, toastError } from "../ui.js";
import { padsHelp, ratingPads } from "../components/pads.js";
import { jointPlot } from "../components/plot.js";
import { LiveStream } from "../events.js";
import { settingsEditor } from "../components/settings-editor.js";
import { settingsTable } from "../components/settings-table.js";
import { subjectForm } from "../components/subject-form.js";
import { phaseTimer } from "../components/phase-timer.js";
import { recordingUpload } from "../components/recording-upload.js";

/** @import { ViewContext } from "../app.js" */

/**
 * @param {HTMLElement} root
 * @param {ViewContext} ctx
 * @param {string[]} params
 */
export async function mount(root, ctx, params) {
  if (params[0] === "session" && params[1]) return mountSession(root, ctx, Number(params[1]));
  if (params[0] === "subject" && params[1]) return mountSubject(root, ctx, Number(params[1]));
  return mountSubjects(root, ctx);
}

/** @param {any} s  a subject */
const bodyText = (s) => `${s.height_cm} cm · ${s.weight_kg} kg · ${s.age_years} y · ${s.sex}`;

/**
 * @param {HTMLElement} root
 * @param {ViewContext} ctx
 * @returns {Promise<null>}
 */
async function mountSubjects(root, ctx) {
  const list = h("div", stateBlock("loading", "Loading subjects…"));
  const side = h("div");
  root.append(
    h(
      "div.grid-2",
      h(
        "section.card",
        { "aria-labelledby": "subjects-title" },
        h("h2", { id: "subjects-title" }, "Choose the subject"),
        list,
      ),
      side,
    ),
  );
  const showForm = () =>
    clear(
      side,
      subjectForm(ctx.meta, {
        onCreated: (s) => {
          toast(`Subject ${s.code} registered`, "ok");
          ctx.navigate(`#/collect/subject/${s.id}`);
        },
      }),
    );
  showForm();
  try {
    const subjects = await api.get("/subjects");
    if (!subjects.length) {
      clear(list, stateBlock("empty", "No subjects yet", "Register the first subject with the form beside this list."));
      return null;
    }
    clear(
      list,
      h(
        "div.subject-list",
        subjects.map((s) =>
          h(
            "a.button.subject-btn",
            { href: `#/collect/subject/${s.id}` },
            h("span.sr-only", "Subject "),
            h("span.code", s.code),
            " ",
            h("span.body", bodyText(s)),
            " ",
            h("span.body", s.physiological_settings ? "IPG known" : "IPG not recorded"),
          ),
        ),
      ),
    );
  } catch (err) {
    clear(list, stateBlock("error", "Subjects could not be loaded", describe(err)));
  }
  return null;
}

/**
 * @param {HTMLElement} root
 * @param {ViewContext} ctx
 * @param {number} subjectId
 * @returns {Promise<null>}
 */
async function mountSubject(root, ctx, subjectId) {
  const { meta } = ctx;
  let subject;
  let sessions;
  try {
    [subject, sessions] = await Promise.all([
      api.get(`/subjects/${subjectId}`),
      api.get(`/sessions?subject_id=${subjectId}&kind=data_collection`),
    ]);
  } catch (err) {
    root.append(
      stateBlock(
        "error",
        "The subject could not be loaded",
        describe(err),
        h("a.button", { href: "#/collect" }, "All subjects"),
      ),
    );
    return null;
  }
  const ipg = settingsEditor(meta, subject.physiological_settings || {}, {
    bounds: subject.safety_bounds,
    idPrefix: "ipg",
  });
  const notes = h("textarea", {
    id: "hardware-notes",
    rows: 2,
    maxlength: 4000,
    placeholder: "e.g. strap sizes, cuff positions",
  });
  const error = h("p.form-error", { role: "alert" });
  // the server's protocols (GET /meta), its default chosen
  const defaultProtocol = protocolOf(meta);
  const start = h("button.primary.big", { type: "submit" }, `Start ${defaultProtocol.label} session`);
  const protoNote = h("p.small.muted", { id: "protocol-note", "data-testid": "protocol-note" });
  const describeProto = () => {
    const chosen = protocolOf(meta, protoSel.value);
    start.textContent = `Start ${chosen.label} session`;
    protoNote.textContent = chosen.description;
  };
  const protoSel = h(
    "select",
    { id: "session-protocol", name: "protocol", "aria-describedby": "protocol-note", onchange: () => describeProto() },
    meta.protocols.map((p) => h("option", { value: p.name, selected: p.name === defaultProtocol.name }, p.label)),
  );
  describeProto();
  const form = h(
    "form.card.stack",
    {
      "aria-labelledby": "new-session-title",
      onsubmit: async (e) => {
        e.preventDefault();
        error.textContent = "";
        start.disabled = true;
        try {
          const s = await api.post("/sessions", {
            subject_id: subject.id,
            kind: "data_collection",
            protocol: protoSel.value,
            ipg_settings: ipg.values(),
            hardware_notes: notes.value,
          });
          ctx.navigate(`#/collect/session/${s.id}`);
        } catch (err) {
          error.textContent = describe(err);
        } finally {
          start.disabled = false;
        }
      },
    },
    h("h2", { id: "new-session-title" }, "New data-collection session"),
    h(
      "p.muted",
      `The 32 sets of the protocol (${defaultProtocol.label} by default) are planned relative to the initial ` +
        "physiological gait (IPG): the settings at which you rated all four phases 3.",
    ),
    h("label", { for: "session-protocol" }, "Protocol"),
    protoSel,
    protoNote,
    h("h3", "IPG settings"),
    subject.physiological_settings
      ? null
      : h("p.form-error", "The IPG of this subject is not recorded: tune it on the robot and enter it here."),
    ipg.el,
    h("label", { for: "hardware-notes" }, "Hardware notes (optional)"),
    notes,
    error,
    start,
  );
  const list = sessions.length
    ? h(
        "table",
        h(
          "thead",
          h(
            "tr",
            ["Session", "Started", "Status", h("span.sr-only", "Open")].map((t) => h("th", { scope: "col" }, t)),
          ),
        ),
        h(
          "tbody",
          sessions.map((s) =>
            h(
              "tr",
              h("td", `#${s.id}`),
              h("td.small", fmtTime(s.started_at)),
              h("td", s.status),
              h(
                "td",
                h(
                  "a.button",
                  {
                    href: `#/collect/session/${s.id}`,
                    "aria-label": `${s.status === "open" ? "Continue" : "Review"} session ${s.id}`,
                  },
                  s.status === "open" ? "Continue" : "Review",
                ),
              ),
            ),
          ),
        ),
      )
    : stateBlock("empty", "No sessions yet", "Start the first data-collection session with the form.");
  root.append(
    h("p", h("a", { href: "#/collect" }, "← All subjects")),
    h(
      "div.grid-2",
      h(
        "section.card",
        { "aria-labelledby": "subject-title" },
        h("h2", { id: "subject-title" }, `Subject ${subject.code}`),
        h("p.muted", bodyText(subject)),
        h("h3", "Sessions"),
        list,
      ),
      form,
    ),
  );
  return null;
}

/**
 * @param {HTMLElement} root
 * @param {ViewContext} ctx
 * @param {number} sessionId
 * @returns {Promise<(() => void) | null>}
 */
async function mountSession(root, ctx, sessionId) {
  const { meta } = ctx;
  let session;
  let protocol;
  let subject;
  try {
    [session, protocol] = await Promise.all([
      api.get(`/sessions/${sessionId}`),
      api.get(`/sessions/${sessionId}/protocol`),
    ]);
    // this tablet's clock minus the server's, to read the server's set timers in local time
    protocol.clockOffset = Date.now() - Date.parse(protocol.now);
    subject = await api.get(`/subjects/${session.subject_id}`);
  } catch (err) {
    root.append(
      stateBlock(
        "error",
        `Session ${sessionId} could not be opened`,
        describe(err),
        h("a.button", { href: "#/collect" }, "All subjects"),
      ),
    );
    return null;
  }
  const ipg = session.ipg_settings || {};
  const closed = session.status !== "open";
  let selected = (protocol.current || protocol.sets[protocol.sets.length - 1]).set;

  const describeSet = (set) => {
    const diffs = meta.settings
      .filter((s) => Math.abs(Number(set.target[s.key]) - Number(ipg[s.key])) > 1e-9)
      .map((s) => `${s.label} ${fmtDelta(s, set.target[s.key] - ipg[s.key])}`);
    return diffs.length ? diffs.join(", ") : "IPG";
  };
  const progressText = h("span");
  // ending the session: a confirmation in place (what stays unrated is said before it is final)
  const finishPanel = h("div.card.finish-panel", { hidden: true, role: "region", "aria-label": "Finish this session" });
  const finishBtn = closed
    ? null
    : h("button", { type: "button", "aria-expanded": "false", onclick: () => askFinish() }, "Finish session…");
  const barInfo = `subject ${subject.code} · ${protocolOf(meta, session.protocol).label}`;
  const head = h(
    "div.trial-bar.collect-bar",
    h("span.title", `Session ${session.id}`),
    h("span.bar-info", { title: barInfo }, barInfo),
    h("span.spacer"),
    progressText,
    finishBtn,
    h("a.button", { href: `#/collect/subject/${subject.id}` }, "Subject & sessions"),
  );
  const listEl = h("ol.set-list", { "aria-label": "Protocol sets" });
  const setTitle = h("h2", { id: "set-title" });
  const setNote = h("p.small.muted");
  const targets = settingsTable(meta, {
    caption: "Target settings of this set",
    valueHeading: "Target",
    compact: true,
  });
  // The running set's timer is kept per session (which set, when it started, when the window
  // opened), so a reload resumes the countdown where it stands instead of starting it again.
  const timerKey = `gaitloop.setTimer.${sessionId}`;
  /** @type {string | null} the run last reported to the server */
  let told = null;
  /** @param {import("../components/phase-timer.js").TimerRun | null} run */
  const keepRun = (run) => {
    const conditionId = run ? protocol.sets.find((x) => x.set === selected).condition_id : null;
    try {
      if (run) localStorage.setItem(timerKey, JSON.stringify({ ...run, condition_id: conditionId }));
      else localStorage.removeItem(timerKey);
    } catch {
      // not kept here (private mode): the server's copy below still resumes it
    }
    // the server keeps the set's timer too (its own clock), for a reload on another tablet
    const phase = run ? (run.ratingAt ? "rating" : "transient") : null;
    const key = run ? `${conditionId}:${phase}:${run.transientAt}` : null;
    if (phase && key !== told) {
      told = key;
      api.post(`/conditions/${conditionId}/timer`, { phase }).catch(() => {});
    }
  };
  const timer = phaseTimer(meta.timing, {
    onPhase: (phase) => {
      pads.setDisabled(closed || phase === "transient");
      updateSave();
    },
    onRun: keepRun,
  });
  const saveBtn = h("button.primary.big", { type: "button", disabled: true, onclick: () => save() }, "Save ratings");
  const saveLock = h("p.small.muted", { hidden: true, "data-testid": "save-lock" });
  const nextBtn = h("button.big", { type: "button", disabled: true, onclick: () => next() }, "Next set →");
  const saveNote = h("p.small", { "aria-live": "polite", "data-testid": "save-note" });
  const pads = ratingPads(meta, { idPrefix: "cpad", onChange: () => updateSave() });
  const plot = jointPlot(meta, {
    emptyTitle: "No live signal yet",
    emptyDetail:
      "Switch on the virtual patient to walk this set on the virtual Lokomat, " +
      "or upload the robot's recording to the condition.",
  });
  const recUpload = recordingUpload(meta, {
    conditionId: () => protocol.sets.find((x) => x.set === selected).condition_id,
    onStored: () => toast(`Recording of set ${selected} stored.`, "ok"),
  });
  // the virtual patient: walks the selected set, streams live angles, stores the recording
  /** @type {LiveStream | null} */
  let walkStream = null;
  const walkNote = h("p.small", { "aria-live": "polite", "data-testid": "walk-note" });
  const walkSpeed = h(
    "select",
    { id: "walk-speed", "aria-label": "Virtual patient speed" },
    virtualSpeedups(meta).map((v) => h("option", { value: String(v) }, `${v}× real time`)),
  );
  const walkBtn = h(
    "button",
    { type: "button", "aria-pressed": "false", onclick: () => toggleWalk() },
    "Walk on the virtual Lokomat",
  );

  // The running set stays in view while rating: its card (title, timer, cues) sticks to the top
  // of the window and the pads follow it directly; the targets and the virtual patient are below.
  // The set list sticks too and leaves the bottom of its column free for the toasts.
  const grid = h(
    "div.collect-grid",
    h(
      "section.card.sets-card",
      { "aria-labelledby": "sets-title" },
      h("h2", { id: "sets-title" }, `${protocol.total} sets`),
      listEl,
    ),
    h(
      "div.stack",
      h(
        "section.card.set-card",
        { "aria-labelledby": "set-title" },
        h("div.set-head", setTitle, closed ? null : timer.cueToggle),
        setNote,
        timer.el,
      ),
      h(
        "div.set-work",
        h(
          "section.card",
          { "aria-labelledby": "pads-title" },
          h("h2", { id: "pads-title" }, "Rate the four phases"),
          closed ? h("p.form-error", `This session is ${session.status}; ratings are closed.`) : null,
          pads.el,
          h("div.row", saveBtn, nextBtn),
          saveLock,
          saveNote,
          h("p.small.muted", "Blinded: you see only your own ratings; other raters' ratings stay hidden."),
          padsHelp(meta),
          h(
            "p.kbd-help",
            h("kbd", "Enter"),
            " save · ",
            h("kbd", "N"),
            " next set · ",
            h("kbd", "Space"),
            " start set / skip transient",
          ),
        ),
        h(
          "section.card",
          { "aria-labelledby": "targets-title" },
          h("h2", { id: "targets-title" }, "Target settings"),
          targets.el,
        ),
      ),
      h(
        "section.card",
        { "aria-labelledby": "cplot-title" },
        h("h2", { id: "cplot-title" }, "Joint angles"),
        closed ? null : h("div.row", walkBtn, walkSpeed),
        walkNote,
        plot.el,
        closed ? null : recUpload.el,
      ),
    ),
  );
  root.append(head, finishPanel, grid);

  // Save follows the pads: locked during the transient (the walking is not steady yet)
  function updateSave() {
    const transient = !closed && timer.phase === "transient";
    saveBtn.disabled = closed || transient || !pads.complete();
    const why = transient
      ? "Saving opens with the rating window: wait for the countdown, or press Skip transient."
      : "";
    saveBtn.title = why;
    saveLock.textContent = why;
    saveLock.hidden = !why;
  }

  async function walkSelected() {
    const set = protocol.sets.find((x) => x.set === selected);
    try {
      await api.post(`/sessions/${sessionId}/virtual-device`, {
        condition_id: set.condition_id,
        speedup: Number(walkSpeed.value),
      });
      walkNote.textContent =
        `Virtual patient walking set ${set.set}; the recording is stored after ` +
        `${meta.timing.transient_s} s transient + ${meta.timing.rating_window_s} s walk.`;
    } catch (err) {
      walkNote.textContent = describe(err);
    }
  }

  async function toggleWalk() {
    if (walkStream) {
      walkStream.close();
      walkStream = null;
      walkBtn.setAttribute("aria-pressed", "false");
      walkBtn.textContent = "Walk on the virtual Lokomat";
      walkNote.textContent = "Virtual patient stopped.";
      api.del(`/sessions/${sessionId}/virtual-device`).catch(() => {});
      return;
    }
    walkBtn.setAttribute("aria-pressed", "true");
    walkBtn.textContent = "Stop the virtual patient";
    plot.clear();
    walkStream = new LiveStream(
      `/sessions/${sessionId}/events`,
      ["state", "measurement", "recording_stored"],
      (kind, d) => {
        if (kind === "measurement") plot.push(d);
        else if (kind === "recording_stored") {
          const walked = protocol.sets.find((x) => x.condition_id === d.condition_id);
          toast(walked ? `Recording of the walk of set ${walked.set} stored.` : "Recording of the walk stored.", "ok");
        }
      },
    );
    await walkSelected();
  }

  function renderList() {
    progressText.textContent = `${protocol.done} of ${protocol.total} sets rated`;
    listEl.replaceChildren(
      ...protocol.sets.map((set) =>
        h(
          "li",
          { "aria-current": set.set === selected ? "step" : null, dataset: { set: String(set.set) } },
          h("span.set-no", String(set.set)),
          h(
            "button.set-btn",
            {
              type: "button",
              onclick: (e) => select(set.set, e.currentTarget.closest("li")),
              "aria-label": `Set ${set.set}: ${describeSet(set)}${set.complete ? ", rated" : ""}`,
            },
            describeSet(set),
          ),
          h(
            "span",
            { class: set.complete ? "done" : "muted", "aria-hidden": "true" },
            set.complete ? "✓" : set.phases_rated.length ? "…" : "",
          ),
        ),
      ),
    );
    keepCurrentInView();
  }

  // The list scrolls on its own (32 sets); keep the current set visible in it without moving the page.
  function keepCurrentInView() {
    const cur = listEl.querySelector('li[aria-current="step"]');
    if (!cur) return;
    const box = listEl.getBoundingClientRect(),
      item = cur.getBoundingClientRect();
    if (item.top < box.top || item.bottom > box.bottom)
      listEl.scrollTop += item.top - box.top - (box.height - item.height) / 2;
  }

  async function renderSet() {
    const set = protocol.sets.find((s) => s.set === selected);
    setTitle.textContent = `Set ${set.set} of ${protocol.total} — ${describeSet(set)}`;
    const notes = [];
    if (set.adjusted?.length)
      notes.push(
        "Adjusted to the device grid, range or safety bounds: " +
          set.adjusted
            .map((/** @type {any} */ a) => specOf(meta, a.key || a.setting)?.label || a.key || JSON.stringify(a))
            .join(", ") +
          ".",
      );
    if (set.no_change) notes.push("This set equals the IPG after adjustment.");
    if (set.same_target_as?.length)
      notes.push(
        `Same settings as set${set.same_target_as.length > 1 ? "s" : ""} ${set.same_target_as.join(", ")} ` +
          "after adjustment: walking both repeats one condition.",
      );
    setNote.textContent = notes.join(" ");
    targets.update(set.target, { compare: ipg, bounds: subject.safety_bounds, fixedValues: set.target });
    pads.reset();
    savedValues = {};
    updateSave();
    nextBtn.disabled = !set.complete;
    saveNote.textContent = set.complete ? "You rated this set already; saving again corrects your ratings." : "";
    if (set.phases_rated.length) {
      try {
        const mine = await api.get(`/conditions/${set.condition_id}/ratings`);
        if (selected === set.set) {
          savedValues = Object.fromEntries(mine.mine.map((r) => [r.phase, r.value]));
          pads.set(savedValues);
        }
        updateSave();
      } catch {
        // the pads stay empty; rating again corrects
      }
    }
  }

  // the pads' values that are stored; anything else on the pads would be lost by leaving the set
  let savedValues = {};
  const unsaved = () =>
    Object.entries(pads.values).some(([k, v]) => v !== undefined && v !== null && savedValues[k] !== v);

  // Another set: ratings entered here but not saved are lost, so ask first (in place).
  /**
   * @param {number} n  the set
   * @param {HTMLElement | null} [where]  where to ask about unsaved ratings (by the set's button)
   */
  function select(n, where = null) {
    if (n !== selected && unsaved() && !closed) {
      const here = selected;
      confirmInline(
        where || listEl.parentElement || listEl,
        `Your ratings of set ${here} are not saved. Leave them and go to set ${n}?`,
        `Go to set ${n} without saving`,
        () => {
          savedValues = { ...pads.values };
          select(n);
        },
      );
      return;
    }
    selected = n;
    timer.reset();
    recUpload.reset();
    renderList();
    renderSet();
    if (walkStream) {
      plot.clear();
      walkSelected();
    }
  }

  async function refresh() {
    protocol = await api.get(`/sessions/${sessionId}/protocol`);
    renderList();
  }

  async function save() {
    const set = protocol.sets.find((s) => s.set === selected);
    const values = { ...pads.values };
    saveBtn.disabled = true;
    saveNote.textContent = "Saving…";
    try {
      await sendReliably(
        "POST",
        `/conditions/${set.condition_id}/ratings`,
        { ratings: values },
        {
          onRetry: () => {
            saveNote.textContent = "Not saved yet: kept and sent once the connection is back.";
          },
        },
      );
    } catch (err) {
      saveNote.textContent = "";
      toastError(err, "Ratings not saved");
      updateSave();
      return;
    }
    // saved: N works from the moment the note says so, also while the list is re-read; the set
    // counts as rated at once (the server confirmed all four phases), so "Finish session…"
    // pressed before the re-read arrives does not count it as unrated
    savedValues = { ...values };
    set.complete = true;
    set.phases_rated = meta.phases.map((p) => p.code);
    const said = meta.phases.map((p) => `${p.code} ${values[p.code]}`);
    saveNote.textContent = `✓ Saved set ${set.set}: ${said.join(" · ")}`;
    updateSave();
    nextBtn.disabled = false;
    nextBtn.focus();
    try {
      await refresh();
    } catch (err) {
      toastError(err, "Saved, but the set list could not be updated");
    }
  }

  function askFinish() {
    const open = protocol.sets.filter((s) => !s.complete).length;
    const total = protocol.sets.length;
    const end = async (status) => {
      for (const b of finishPanel.querySelectorAll("button")) b.disabled = true;
      try {
        await api.patch(`/sessions/${sessionId}`, { status });
      } catch (err) {
        toastError(err, `Session ${sessionId} was not ${status}`);
        for (const b of finishPanel.querySelectorAll("button")) b.disabled = false;
        return;
      }
      toast(`Session ${sessionId} ${status}: it takes no more ratings.`, "ok");
      ctx.navigate(`#/collect/subject/${subject.id}`);
    };
    const cancel = () => {
      finishPanel.hidden = true;
      finishBtn?.setAttribute("aria-expanded", "false");
      finishBtn?.focus();
    };
    clear(
      finishPanel,
      h(
        "p",
        { "data-testid": "finish-summary" },
        open
          ? `You have not rated ${open} of the ${total} sets. ` +
              "They stay unrated: a finished or aborted session takes no more ratings."
          : `You rated all ${total} sets. A finished session takes no more ratings.`,
      ),
      // with sets unrated the safe choice comes first and is the primary one: finishing is final
      open
        ? h(
            "div.row",
            h("button.primary", { type: "button", onclick: cancel, "data-testid": "keep-rating" }, "Keep rating"),
            h("button", { type: "button", onclick: () => end("finished") }, `Finish with ${open} sets unrated`),
            h("button.danger", { type: "button", onclick: () => end("aborted") }, "Abort session"),
          )
        : h(
            "div.row",
            h("button.primary", { type: "button", onclick: () => end("finished") }, "Finish session"),
            h("button.ghost", { type: "button", onclick: cancel }, "Keep rating"),
          ),
    );
    finishPanel.hidden = false;
    finishBtn?.setAttribute("aria-expanded", "true");
    finishPanel.querySelector("button")?.focus();
  }

  function next() {
    const after = protocol.sets.find((s) => s.set > selected && !s.complete) || protocol.current;
    if (!after) {
      toast(`All ${protocol.total} sets are rated. Thank you!`, "ok");
      return;
    }
    select(after.set);
    // scrolled down (to the targets, say): back to where the set card and the pads start
    const top = grid.getBoundingClientRect().top;
    if (top < 0) window.scrollBy(0, top - 8);
  }

  const onKey = (e) => {
    if (typingIn(e) || e.ctrlKey || e.metaKey || e.altKey) return;
    if (pads.keydown(e)) return e.preventDefault();
    // Enter saves unless it presses a focused button; a focused pad is a radio, which Enter does not choose
    const onButton =
      document.activeElement instanceof HTMLButtonElement && !document.activeElement.classList.contains("pad");
    if (e.key === "Enter" && !saveBtn.disabled && !onButton) {
      e.preventDefault();
      save();
    } else if (e.key.toLowerCase() === "n" && !nextBtn.disabled) {
      e.preventDefault();
      next();
    } else if (e.key === " " && !(document.activeElement instanceof HTMLButtonElement)) {
      e.preventDefault();
      timer.advance();
    }
  };
  document.addEventListener("keydown", onKey);
  // a set timed before a reload (or before leaving the page): back to that set, timer running
  /** @type {{ condition_id: number, transientAt: number, ratingAt: number | null } | null} */
  let kept = null;
  try {
    kept = JSON.parse(localStorage.getItem(timerKey) || "null");
  } catch {
    kept = null;
  }
  const keptFor = (meta.timing.transient_s + meta.timing.rating_window_s) * 1000 + 30 * 60 * 1000;
  if (!kept) {
    // nothing kept in this browser: the server's timer of the set started last
    /** @param {string | null | undefined} iso  a server time, in this tablet's clock */
    const local = (iso) => (iso ? Date.parse(iso) + protocol.clockOffset : null);
    const last = protocol.sets
      .filter((x) => x.started_at)
      .sort((a, b) => Date.parse(b.started_at) - Date.parse(a.started_at))[0];
    const windowEnd =
      last &&
      (local(last.steady_at) ?? local(last.started_at) + meta.timing.transient_s * 1000) +
        meta.timing.rating_window_s * 1000;
    // only a set whose rating window is still open: a finished one is no timer to resume
    if (last && Date.now() < windowEnd)
      kept = {
        condition_id: last.condition_id,
        transientAt: local(last.started_at) ?? NaN,
        ratingAt: local(last.steady_at),
      };
  }
  const keptSet = kept ? protocol.sets.find((x) => x.condition_id === kept?.condition_id) : null;
  if (closed || !kept || !keptSet || !(Date.now() - kept.transientAt < keptFor)) {
    kept = null;
    keepRun(null);
  } else {
    selected = keptSet.set;
  }
  if (closed) timer.lock(`This session is ${session.status}: there are no sets left to time.`);
  renderList();
  renderSet();
  pads.setDisabled(closed);
  if (kept) timer.resume(kept);
  return () => {
    timer.stop();
    document.removeEventListener("keydown", onKey);
    if (walkStream) {
      walkStream.close();
      api.del(`/sessions/${sessionId}/virtual-device`).catch(() => {});
    }
  };
}
