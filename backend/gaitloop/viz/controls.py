"""The viewer's side panel (viser GUI): view options only — nothing here changes a trial.

Trial dropdown (running trials, plus the one shown), landscape phase, ghost on/off and
placement, playback speed, a legend of the phase colours, and an info text that states the open
recommendation and where its ghost comes from. GUI callbacks run on viser's threads and only set
fields of the :class:`~gaitloop.viz.state.ClientState`; the worker applies them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from gaitloop.core.phases import PHASE_LABELS, PHASE_WINDOWS, PHASES, Phase
from gaitloop.core.settings import SETTING_KEYS, SETTINGS
from gaitloop.viz import kinematics as kin
from gaitloop.viz.feed import TrialSummary, TrialView
from gaitloop.viz.ghost import SOURCE_NOTES, Cycle
from gaitloop.viz.state import ClientState, TrialState

__all__ = ["NO_TRIAL", "PLACEMENTS", "SPEEDS", "build_controls", "info_text", "legend",
           "update_options"]

SPEEDS = {"1× live": 1.0, "½× slow": 0.5, "¼× slow": 0.25}
PLACEMENTS = ("beside", "overlay")
NO_TRIAL = "— no running trial —"


def build_controls(cv: ClientState) -> None:
    """Add the panel's widgets to the client's GUI and wire them to ``cv``."""
    g = cv.client.gui
    cv.gui["info"] = g.add_markdown("**gaitloop 3D** — waiting for a trial …")
    cv.gui["trial"] = g.add_dropdown("Trial", (NO_TRIAL,), initial_value=NO_TRIAL)
    cv.gui["phase"] = g.add_dropdown("Landscape phase", tuple(p.value for p in PHASES),
                                     initial_value=cv.phase.value)
    cv.gui["ghost"] = g.add_checkbox("Ghost (proposed settings)", initial_value=True)
    cv.gui["placement"] = g.add_dropdown("Ghost placement", tuple(PLACEMENTS),
                                         initial_value="beside")
    cv.gui["speed"] = g.add_dropdown("Speed", tuple(SPEEDS), initial_value="1× live")
    cv.gui["legend"] = g.add_markdown(legend())

    @cv.gui["trial"].on_update
    def _(_e) -> None:
        tid = cv.options.get(cv.gui["trial"].value)
        if tid is not None:
            cv.requested = tid

    @cv.gui["phase"].on_update
    def _(_e) -> None:
        cv.phase = Phase(cv.gui["phase"].value)

    @cv.gui["ghost"].on_update
    def _(_e) -> None:
        cv.show_ghost = bool(cv.gui["ghost"].value)

    @cv.gui["placement"].on_update
    def _(_e) -> None:
        cv.ghost_beside = cv.gui["placement"].value == "beside"

    @cv.gui["speed"].on_update
    def _(_e) -> None:
        cv.speed = SPEEDS.get(cv.gui["speed"].value, 1.0)


def legend() -> str:
    """The phase colours and windows (paper Fig. 5), and what the two leg layers are."""
    rows = " · ".join(
        f"<span style='color:rgb{kin.PHASE_COLORS[p]}'>■</span> {p.value} "
        f"{PHASE_LABELS[p].lower()} {PHASE_WINDOWS[p][0]:g}–{PHASE_WINDOWS[p][1]:g} %"
        for p in PHASES)
    return (f"<small>{rows}<br>Dark legs: measured · blue, translucent: ghost of the "
            f"proposed settings.</small>")


def info_text(view: TrialView | None, ghost: Cycle | None, cv: ClientState) -> str:
    """Markdown: the trial, its step, the open recommendation and the ghost's source."""
    if view is None:
        return "**gaitloop 3D** — no running trial selected."
    lines = [f"**{view.label}** · {view.device} device · step {view.step_index}"
             + ("" if view.state == "running" else f" · *{view.state}*")]
    rec = view.recommendation
    if rec and rec.get("stop"):
        lines.append("Recommendation: **stop** (the algorithm judges the gait physiological)")
    elif rec and rec.get("setting"):
        k = SETTING_KEYS.index(rec["setting"])
        spec = SETTINGS[k]
        unit = {"deg": "°", "-": ""}.get(spec.unit, f" {spec.unit}")
        lines.append(f"Recommendation: **{spec.label} {rec['from']:g}{unit} → "
                     f"{rec['to']:g}{unit}**")
        if ghost is not None:
            lines.append(SOURCE_NOTES[ghost.source])
        elif view.device == "virtual":
            lines.append("Ghost: not available.")
        else:
            lines.append("Ghost: waiting for a full measured gait cycle.")
    else:
        lines.append("No open recommendation (measuring).")
    if not cv.show_ghost and ghost is not None:
        lines.append("*(ghost hidden)*")
    return "  \n".join(lines)


def update_options(cv: ClientState, live: Sequence[TrialSummary],
                   trials: Mapping[int, TrialState]) -> None:
    """Keep the trial dropdown's options (``live`` trials, plus the one shown) and value."""
    opts: dict[str, int | None] = {s.label: s.trial_id for s in live}
    if cv.trial_id is not None and cv.trial_id not in opts.values():
        t = trials.get(cv.trial_id)
        label = t.view.label if t is not None and t.view is not None else f"Trial {cv.trial_id}"
        opts[label] = cv.trial_id
    if not opts:
        opts = {NO_TRIAL: None}
    current = next((k for k, v in opts.items() if v == cv.trial_id), next(iter(opts)))
    if opts != cv.options:
        cv.options = opts
        dd = cv.gui["trial"]
        dd.options = tuple(opts)
        dd.value = current
    elif cv.gui["trial"].value != current and cv.requested in (None, cv.trial_id):
        cv.gui["trial"].value = current
