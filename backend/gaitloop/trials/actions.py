"""Live trials as units of work: start, respond, apply, rate, mark physiological, finish.

Each function runs inside the caller's transaction, records an audit entry and publishes the
matching event; the trial engine (:mod:`gaitloop.trials.engine`) turns device samples into
measurements and recommendations. Step ``n`` of a trial is: the condition walked after ``n``
adaptations (step 0 = the initial settings), the recommendation computed from its measurement,
the clinician's response, and the change applied — which opens step ``n + 1``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from gaitloop.core import settings as core_settings
from gaitloop.core.phases import PHASES
from gaitloop.core.protocol import DEFAULT_STRATEGY, LIVE_STRATEGIES, READS_RATINGS, SCENARIOS
from gaitloop.core.settings import FIXED_DEFAULTS, SETTING_KEYS, SettingsError
from gaitloop.db.base import utcnow
from gaitloop.db.hooks import on_commit
from gaitloop.db.models import (
    AuditEntry,
    Condition,
    ModelVersion,
    Rating,
    StudySession,
    Subject,
    Trial,
    TrialStep,
    User,
)
from gaitloop.db.rows import existing
from gaitloop.errors import DomainError
from gaitloop.runtime import audit, events
from gaitloop.runtime.virtual_device import virtual_body
from gaitloop.sim.protocols import scenario_settings
from gaitloop.study.subjects import bounds_of
from gaitloop.trials.recommenders import load_model
from gaitloop.trials.schemas import DEVICES, SPEEDUP_MAX, SPEEDUP_MIN

if TYPE_CHECKING:  # the engine imports this module
    from gaitloop.trials.engine import TrialEngine

__all__ = [
    "TrialError",
    "apply_change",
    "begin_trial",
    "current_step",
    "finish_trial",
    "get_trial",
    "mark_physiological",
    "rate_step",
    "request_unrated_recommendation",
    "respond",
    "start_trial",
    "step_by_index",
]

ANSWERS = ("agree", "disagree", "unsure")


class TrialError(DomainError):
    """A request the trial's state does not allow."""


@dataclass(frozen=True)
class StartRequest:
    subject_id: int
    device: str
    initial_settings: dict[str, float] | None = None
    scenario: int | None = None
    speedup: float = 1.0
    strategy: str | None = None
    model_id: int | None = None


def _validated(subject: Subject, values: dict[str, float]) -> dict[str, float]:
    try:
        full = core_settings.validate(values, bounds_of(subject))
    except SettingsError as exc:
        raise TrialError("invalid", str(exc), exc.field or "settings") from None
    return {k: full[k] for k in SETTING_KEYS}


def _condition_settings(adapted: dict[str, float]) -> dict[str, float]:
    return {**adapted, **FIXED_DEFAULTS}


def start_trial(
    session: Session,
    actor: Any,
    req: StartRequest,
    initial_settings: dict[str, float],
) -> Trial:
    """Create the closed-loop session, the trial, and step 0 at ``initial_settings``.

    ``initial_settings`` is already resolved (a scenario's deviation applied by the caller).
    """
    subject = session.get(Subject, req.subject_id)
    if subject is None:
        raise TrialError("not_found", f"subject {req.subject_id} not found", "subject_id",
                         status=404)
    if req.device not in DEVICES:
        raise TrialError("invalid", f"device must be {' or '.join(map(repr, DEVICES))}", "device")
    if req.scenario is not None and not 1 <= req.scenario <= 10:
        raise TrialError("invalid", "scenario must be 1–10 (paper Table VI)", "scenario")
    if not SPEEDUP_MIN <= req.speedup <= SPEEDUP_MAX:
        raise TrialError("invalid", f"speedup must be between {SPEEDUP_MIN:g} and "
                         f"{SPEEDUP_MAX:g}", "speedup")
    if req.model_id is not None:
        model = session.get(ModelVersion, req.model_id)
        if model is None or model.status != "ready":
            raise TrialError("not_found", f"model {req.model_id} is not ready", "model_id",
                             status=404)
    else:
        model = session.scalar(select(ModelVersion).where(ModelVersion.active.is_(True)))
        if model is None:
            raise TrialError("no_active_model",
                             "no active model: a researcher must train and activate one first",
                             status=409)
    strategy = req.strategy or model.strategy or DEFAULT_STRATEGY
    if strategy not in LIVE_STRATEGIES:
        raise TrialError("invalid", f"strategy must be one of {', '.join(LIVE_STRATEGIES)}",
                         "strategy")
    if strategy == "forward" and not (model.parameters or {}).get("forward"):
        raise TrialError("invalid",
                         f"model version {model.version} has no forward model: choose the paper "
                         "strategy, or train a version with the forward strategy", "strategy")
    try:  # parsed once per process: a stored format this release cannot read is refused now
        if model.parameters is not None:
            load_model(model)
    except ValueError as exc:
        raise TrialError("model_outdated",
                         f"model version {model.version} cannot be used ({exc}); a researcher "
                         "must train a new version", "model_id", status=409) from None
    adapted = _validated(subject, initial_settings)
    visit = StudySession(
        subject_id=subject.id, kind="closed_loop", operator_id=getattr(actor, "user_id", None),
        fixed_settings=dict(FIXED_DEFAULTS),
        source="simulator" if req.device == "virtual" else "clinic",
    )
    session.add(visit)
    session.flush()
    trial = Trial(
        session_id=visit.id, model_id=model.id, strategy=strategy, device=req.device,
        scenario=req.scenario, speedup=req.speedup, state="running",
        initial_settings=adapted, current_settings=adapted, locked=[],
        created_by_id=getattr(actor, "user_id", None),
    )
    session.add(trial)
    session.flush()
    cond = Condition(session_id=visit.id, index=0, settings=_condition_settings(adapted),
                     label="initial", started_at=utcnow())
    session.add(cond)
    session.flush()
    session.add(TrialStep(trial_id=trial.id, index=0, condition_id=cond.id, model_id=model.id,
                          strategy=strategy))
    session.flush()
    audit.record(session, actor, "trial.start", "trial", trial.id, None,
                 {"subject_id": subject.id, "device": req.device, "scenario": req.scenario,
                  "settings": adapted, "model_id": model.id, "strategy": strategy})
    events.publish(session, events.trial_stream(trial.id), "trial_started",
                   {"trial_id": trial.id, "settings": adapted, "step": 0})
    return trial


def _scenario_settings(subject: Subject, scenario: int) -> dict[str, float]:
    """A Table VI scenario's initial settings on the virtual device: the scenario deviates from
    the virtual subject's hidden IPG, which only the simulator knows (hence ``gaitloop.sim``)."""
    body = virtual_body(subject.code, subject.height_cm, subject.weight_kg, subject.age_years,
                        subject.sex)
    values = scenario_settings(body, SCENARIOS[scenario - 1])
    return {k: float(v) for k, v in zip(SETTING_KEYS, values, strict=True)}


def begin_trial(session: Session, actor: Any, req: StartRequest,
                engine: TrialEngine | None = None) -> Trial:
    """Start a trial at ``req.initial_settings`` — or, on the virtual device, at the settings of
    Table VI scenario ``req.scenario`` — (:func:`start_trial`); a virtual trial's device starts
    walking on ``engine`` once the caller commits."""
    subject = session.get(Subject, req.subject_id)
    if subject is None:
        raise TrialError("not_found", f"subject {req.subject_id} not found", "subject_id",
                         status=404)
    if req.initial_settings is not None:
        initial = req.initial_settings
    elif req.scenario is not None and req.device == "virtual":
        initial = _scenario_settings(subject, req.scenario)
    else:
        raise TrialError("invalid", "give initial_settings (or a scenario on the virtual device)",
                         "initial_settings")
    trial = start_trial(session, actor, req, initial)
    if engine is not None and trial.device == "virtual":
        trial_id = trial.id

        def walk() -> None:
            engine.start_virtual(trial_id)

        on_commit(session, walk)
    return trial


def get_trial(session: Session, trial_id: int) -> Trial:
    """The trial ``trial_id`` in any state, or TrialError 404."""
    return _trial(session, trial_id, running=False)


def _trial(session: Session, trial_id: int, *, running: bool = True, lock: bool = False) -> Trial:
    trial = session.get(Trial, trial_id, with_for_update=lock)
    if trial is None:
        raise TrialError("not_found", f"trial {trial_id} not found", status=404)
    if running and trial.state != "running":
        raise TrialError("trial_finished", f"trial {trial_id} is {trial.state}", status=409)
    return trial


def step_by_index(session: Session, trial_id: int, index: int) -> TrialStep:
    step = session.scalar(
        select(TrialStep).where(TrialStep.trial_id == trial_id, TrialStep.index == index)
    )
    if step is None:
        raise TrialError("not_found", f"trial {trial_id} has no step {index}", status=404)
    return step


def current_step(session: Session, trial_id: int) -> TrialStep:
    """The trial's latest step (one query)."""
    step = session.scalar(select(TrialStep).where(TrialStep.trial_id == trial_id)
                          .order_by(TrialStep.index.desc()).limit(1))
    if step is None:
        raise TrialError("not_found", f"trial {trial_id} has no step 0", status=404)
    return step


def respond(
    session: Session, actor: Any, trial_id: int, index: int, answer: str,
    client_id: str, reason: str | None = None,
) -> tuple[TrialStep, bool]:
    """Log ✓/✗/? for a step's recommendation. Idempotent by ``client_id``.

    Returns (step, created): ``created`` is False when this client_id was already logged (the
    retry of a request whose answer was lost), in which case nothing changes.
    """
    if answer not in ANSWERS:
        raise TrialError("invalid", "answer must be agree, disagree or unsure", "answer")
    if not client_id or len(client_id) > 64:
        raise TrialError("invalid", "client_id must be 1–64 characters", "client_id")
    # The trial's row lock makes its answers one at a time (PostgreSQL: simultaneous retries
    # would otherwise each see "not logged yet"; SQLite's writer queue already serialises them).
    trial = _trial(session, trial_id, running=False, lock=True)
    step = step_by_index(session, trial.id, index)
    if step.response_client_id == client_id or client_id in _earlier_answer_ids(session, step):
        return step, False  # a retry, also after the trial finished or a newer answer: no change
    other = session.scalar(select(TrialStep.index).where(
        TrialStep.trial_id == trial.id, TrialStep.response_client_id == client_id))
    if other is not None:
        raise TrialError("conflict", f"client_id {client_id!r} already answered step "
                                     f"{other}; each answer needs its own", "client_id", status=409)
    if trial.state != "running":
        raise TrialError("trial_finished",
                         f"trial {trial_id} is {trial.state}: its answers are final", status=409)
    if step.recommendation is None:
        raise TrialError("no_recommendation", f"step {index} has no recommendation yet", status=409)
    before = {"response": step.response, "reason": step.response_reason}
    step.response = answer
    step.response_reason = (reason or None) and reason[:2000]
    step.response_client_id = client_id
    step.response_user_id = getattr(actor, "user_id", None)
    step.response_at = utcnow()
    session.flush()
    audit.record(session, actor, "trial.response", "trial_step", step.id, before,
                 {"response": answer, "reason": step.response_reason, "client_id": client_id})
    events.publish(session, events.trial_stream(trial.id), "response_logged",
                   {"step": index, "answer": answer, "reason": step.response_reason,
                    "by": getattr(actor, "username", str(actor))})
    return step, True


def _earlier_answer_ids(session: Session, step: TrialStep) -> set[str]:
    """The client_ids of answers to ``step`` that a later answer replaced (from the audit)."""
    rows = session.scalars(select(AuditEntry.after).where(
        AuditEntry.action == "trial.response", AuditEntry.entity == "trial_step",
        AuditEntry.entity_id == str(step.id)))
    return {a["client_id"] for a in rows if isinstance(a, dict) and a.get("client_id")}


def apply_change(
    session: Session, actor: Any, trial_id: int, index: int,
    settings: dict[str, float] | None = None,
) -> TrialStep:
    """Apply the recommendation of step ``index`` (or the clinician's own ``settings``).

    ``settings`` may name only the keys that change. Opens step ``index + 1`` with a new condition
    and publishes ``settings_applied`` (the device — virtual or a robot adapter — acts on it).
    """
    trial = _trial(session, trial_id)
    step = step_by_index(session, trial.id, index)
    if step.applied_settings is not None:
        raise TrialError("already_applied", f"step {index} was applied already", status=409)
    latest = current_step(session, trial.id)
    if latest.index != index:
        raise TrialError("not_current", f"step {index} is not the current step", status=409)
    current = dict(trial.current_settings)
    if settings:
        unknown = [k for k in settings if k not in SETTING_KEYS]
        if unknown:
            raise TrialError("invalid", f"unknown setting {unknown[0]!r}", unknown[0])
        target = {**current, **{k: float(v) for k, v in settings.items()}}
        source = "clinician"
    else:
        rec = step.recommendation
        if rec is None:
            raise TrialError("no_recommendation", f"step {index} has no recommendation yet",
                             status=409)
        if rec.get("stop") or not rec.get("setting"):
            raise TrialError("stop", "the recommendation is to stop; choose settings to apply",
                             "settings", status=409)
        target = {**current, rec["setting"]: float(rec["proposed"][rec["setting"]])}
        source = "recommendation"
    subject = existing(session, Subject,
                       existing(session, StudySession, trial.session_id).subject_id)
    target = _validated(subject, target)
    changed = {k: {"from": current[k], "to": target[k]} for k in SETTING_KEYS
               if abs(target[k] - current[k]) > 1e-9}
    if not changed:
        raise TrialError("no_change", "the settings to apply equal the current ones", "settings")
    step.applied_settings = target
    step.applied_change = {"source": source, "changes": changed}
    step.applied_by_id = getattr(actor, "user_id", None)
    step.applied_at = utcnow()
    trial.current_settings = target
    cond = Condition(session_id=trial.session_id, index=index + 1,
                     settings=_condition_settings(target), label=f"after step {index}",
                     started_at=utcnow())
    session.add(cond)
    session.flush()
    session.add(TrialStep(trial_id=trial.id, index=index + 1, condition_id=cond.id,
                          model_id=trial.model_id, strategy=trial.strategy))
    session.flush()
    audit.record(session, actor, "trial.apply", "trial", trial.id,
                 {"settings": current}, {"settings": target, "step": index, "source": source})
    events.publish(session, events.trial_stream(trial.id), "settings_applied",
                   {"step": index, "next_step": index + 1, "settings": target,
                    "changes": changed, "source": source})
    return step


def rate_step(
    session: Session, actor: Any, trial_id: int, index: int, ratings: dict[str, int],
    engine: TrialEngine | None = None,
) -> TrialStep:
    """Store the four phase ratings (1–3) of a step's condition by the caller; sets ratings_sum.
    The first person to rate a step is its rater; another one gets 409. Once the caller commits,
    ``engine`` hears of them: a strategy that reads the walk's ratings recommends when the step
    is also measured.

    Only while the trial runs: finishing writes the trial's outcome from the steps' sums, and a
    later rating would change a step's sum behind it (409 ``trial_finished``)."""
    trial = _trial(session, trial_id)
    step = step_by_index(session, trial.id, index)
    codes = [p.value for p in PHASES]
    if sorted(ratings) != sorted(codes):
        raise TrialError("invalid", "rate all four phases: HS, MS, TO, MSW", "ratings")
    for phase, value in ratings.items():
        if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= 3:
            raise TrialError("invalid", f"{phase}: rating must be 1, 2 or 3", phase)
    user_id = getattr(actor, "user_id", None)
    if user_id is None:
        raise TrialError("forbidden", "ratings need a signed-in rater", status=403)
    # One rater per step: the strategy reads one set of ratings, and the step's sum (shown to
    # everyone watching the trial) must not reveal one rater's marks to another.
    other = session.scalar(select(User.username).join(Rating, Rating.rater_id == User.id).where(
        Rating.condition_id == step.condition_id, Rating.rater_id != user_id).limit(1))
    if other is not None:
        raise TrialError("conflict", f"step {index} is rated by {other}; a trial step has "
                                     "one rater", "ratings", status=409)
    before = {}
    for phase, value in ratings.items():
        row = session.scalar(select(Rating).where(
            Rating.condition_id == step.condition_id, Rating.rater_id == user_id,
            Rating.phase == phase))
        if row is None:
            session.add(Rating(condition_id=step.condition_id, rater_id=user_id, phase=phase,
                               value=value))
        elif row.value != value:
            before[phase] = row.value
            row.value, row.version, row.updated_at = value, row.version + 1, utcnow()
    step.ratings_sum = int(sum(ratings.values()))
    session.flush()
    audit.record(session, actor, "trial.rate", "trial_step", step.id, before or None,
                 {"ratings": ratings, "sum": step.ratings_sum})
    events.publish(session, events.trial_stream(trial.id), "ratings_logged",
                   {"step": index, "ratings": ratings, "sum": step.ratings_sum})
    if engine is not None:
        on_commit(session, lambda: engine.ratings_saved(trial_id, index))
    return step


def request_unrated_recommendation(
    session: Session, actor: Any, trial_id: int, index: int, engine: TrialEngine | None = None,
) -> TrialStep:
    """The clinician asks for the recommendation of a measured step without its ratings.

    For strategies that read the walk's ratings the recommendation waits for them; when nobody
    rates, the clinician may ask without (audited; the recommendation then says
    ``with_ratings: false``). ``engine`` gets the step once the caller commits.
    """
    trial = _trial(session, trial_id)
    step = step_by_index(session, trial.id, index)
    if current_step(session, trial.id).index != index:
        raise TrialError("not_current", f"step {index} is not the current step", status=409)
    if step.recommendation is not None:
        raise TrialError("already_recommended", f"step {index} has its recommendation", status=409)
    if step.measured_features is None:
        raise TrialError("not_measured", f"step {index} is still being measured", status=409)
    if trial.strategy not in READS_RATINGS:
        raise TrialError("not_waiting", f"the {trial.strategy} strategy does not wait for ratings",
                         status=409)
    audit.record(session, actor, "trial.recommend_unrated", "trial_step", step.id, None,
                 {"step": index})
    if engine is not None:
        on_commit(session, lambda: engine.recommend_unrated(trial_id, index))
    return step


def mark_physiological(session: Session, actor: Any, trial_id: int) -> TrialStep:
    """The therapist judges the current gait physiological (the paper's square marker)."""
    trial = _trial(session, trial_id)
    step = current_step(session, trial.id)
    step.therapist_physiological = True
    session.flush()
    audit.record(session, actor, "trial.physiological", "trial_step", step.id, None,
                 {"step": step.index})
    events.publish(session, events.trial_stream(trial.id), "physiological",
                   {"step": step.index})
    return step


def finish_trial(session: Session, actor: Any, trial_id: int, aborted: bool = False,
                 engine: TrialEngine | None = None) -> Trial:
    """End the trial and its session with the outcome; ``engine`` stops its virtual device once
    the caller commits."""
    trial = _trial(session, trial_id)
    trial.state = "aborted" if aborted else "finished"
    trial.finished_at = utcnow()
    visit = existing(session, StudySession, trial.session_id)
    visit.status = "aborted" if aborted else "finished"
    visit.ended_at = trial.finished_at
    trial.outcome = outcome_summary(session, trial)
    session.flush()
    audit.record(session, actor, "trial.finish", "trial", trial.id, {"state": "running"},
                 {"state": trial.state, "outcome": trial.outcome})
    events.publish(session, events.trial_stream(trial.id), "trial_finished",
                   {"state": trial.state, "outcome": trial.outcome})
    if engine is not None:
        on_commit(session, lambda: engine.stop(trial_id))
    return trial


def _steps(session: Session, trial_id: int) -> list[TrialStep]:
    return list(session.scalars(
        select(TrialStep).where(TrialStep.trial_id == trial_id).order_by(TrialStep.index)))


def outcome_summary(session: Session, trial: Trial) -> dict[str, Any]:
    """Where the therapist and the algorithm said physiological, and the ratings sums."""
    steps = _steps(session, trial.id)
    therapist = next((s.index for s in steps if s.therapist_physiological), None)
    algorithm = next((s.index for s in steps if s.algorithm_stop), None)
    return {
        "adaptations": sum(1 for s in steps if s.applied_settings is not None),
        "therapist_physiological_step": therapist,
        "algorithm_stop_step": algorithm,
        "ratings_sums": [s.ratings_sum for s in steps],
        "responses": {a: sum(1 for s in steps if s.response == a) for a in ANSWERS},
    }
