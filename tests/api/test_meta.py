"""GET /api/v1/meta: the paper's vocabulary for clients, the same for everybody."""

from __future__ import annotations

from fastapi.testclient import TestClient

from gaitloop.core import protocol
from gaitloop.core.protocol import SCENARIOS
from gaitloop.core.settings import SETTING_KEYS
from gaitloop.runtime.events import EPHEMERAL_KINDS, TRIAL_EVENT_KINDS

API = "/api/v1"


def test_meta_lists_settings_phases_ratings_and_scenarios(api_app) -> None:  # type: ignore[no-untyped-def]
    with TestClient(api_app) as client:
        res = client.get(f"{API}/meta")
    assert res.status_code == 200
    body = res.json()
    assert [s["key"] for s in body["settings"]] == list(SETTING_KEYS)
    knee = body["settings"][2]
    assert knee == {"key": "knee_rom", "label": "Knee ROM", "unit": "deg", "step": 3.0,
                    "lo": 32.0, "hi": 77.0, "decimals": 0, "resolution": 3.0,
                    "input_step": 3.0, "symbol": "s3"}
    bws = body["settings"][6]
    assert (bws["step"], bws["resolution"], bws["input_step"]) == (5.0, 0.1, 1.0)
    assert [f["key"] for f in body["fixed_settings"]] == ["guidance_force", "pelvic"]
    assert body["fixed_settings"][0]["default"] == 100.0
    assert [p["code"] for p in body["phases"]] == ["HS", "MS", "TO", "MSW"]
    assert body["phases"][0]["window"] == [34.5, 47.5]
    assert [r["meaning"] for r in body["ratings"]] == [
        "Safe, but not physiological", "Safe, not entirely physiological",
        "Safe and physiological"]
    assert len(body["scenarios"]) == 10 == len(SCENARIOS)
    assert body["scenarios"][0]["title"] == "Limited foot clearance, foot dropping"
    assert body["scenarios"][0]["rule"] == [{"setting": "knee_rom", "direction": 1}]
    assert body["timing"] == {"transient_s": 15.0, "rating_window_s": 60.0,
                              "trial_measure_s": 60.0, "no_samples_s": 20}
    assert [o["name"] for o in body["observations"]] == list(protocol.OBSERVATION_LABELS)
    assert {o for sc in body["scenarios"] for o in sc["observations"]} <= set(
        protocol.OBSERVATION_LABELS)


def test_meta_publishes_the_core_strategies_stop_reasons_and_event_kinds(api_app) -> None:  # type: ignore[no-untyped-def]
    with TestClient(api_app) as client:
        body = client.get(f"{API}/meta").json()
    strategies = body["strategies"]
    assert [s["name"] for s in strategies] == list(protocol.STRATEGY_LABELS)
    for s in strategies:
        assert s["label"] == protocol.STRATEGY_LABELS[s["name"]]
        assert s["live"] == (s["name"] in protocol.LIVE_STRATEGIES)
        assert s["live"] != (s["name"] in protocol.SIMULATOR_STRATEGIES)
        assert s["reads_ratings"] == (s["name"] in protocol.READS_RATINGS)
    assert [s["name"] for s in strategies if s["default"]] == [protocol.DEFAULT_STRATEGY]
    assert [(r["code"], r["headline"], r["explanation"]) for r in body["stop_reasons"]] == [
        (code, *words) for code, words in protocol.STOP_REASONS.items()]
    assert [(e["kind"], e["meaning"]) for e in body["event_kinds"]] == list(
        TRIAL_EVENT_KINDS.items())
    assert {e["kind"] for e in body["event_kinds"] if not e["persisted"]} == set(EPHEMERAL_KINDS)


def test_meta_needs_no_session_and_is_read_only(api_app) -> None:  # type: ignore[no-untyped-def]
    with TestClient(api_app) as client:
        assert client.get(f"{API}/meta").status_code == 200
        assert client.post(f"{API}/meta", json={}).status_code == 405


def test_meta_publishes_the_product_lists_from_their_one_definition(api_app) -> None:  # type: ignore[no-untyped-def]
    from typing import get_args

    from gaitloop.core.trials import RESPONSE_LABELS, RESPONSES
    from gaitloop.db.models import ROLE_LABELS, ROLES
    from gaitloop.db.models.learning import JOB_FINAL_STATUSES, JOB_STATUS_LABELS, JOB_STATUSES
    from gaitloop.db.models.study import SESSION_KIND_LABELS, SESSION_KINDS
    from gaitloop.study.protocol_plans import (
        DEFAULT_PROTOCOL,
        PROTOCOL_DESCRIPTIONS,
        PROTOCOL_LABELS,
        PROTOCOLS,
    )
    from gaitloop.study.subject_schemas import Sex
    from gaitloop.trials.schemas import (
        DEVICE_LABELS,
        DEVICES,
        SPEEDUP_MAX,
        SPEEDUP_MIN,
        VIRTUAL_SPEEDUPS,
        ResponseIn,
        TrialIn,
    )

    with TestClient(api_app) as client:
        body = client.get(f"{API}/meta").json()
    assert body["roles"] == [{"name": r, "label": ROLE_LABELS[r]} for r in ROLES]
    assert body["roles"][-1] == {"name": "admin", "label": "Administrator"}
    assert body["protocols"] == [
        {"name": p, "label": PROTOCOL_LABELS[p], "description": PROTOCOL_DESCRIPTIONS[p],
         "default": p == DEFAULT_PROTOCOL} for p in PROTOCOLS]
    assert [p["name"] for p in body["protocols"] if p["default"]] == ["table8"]
    assert [d["name"] for d in body["devices"]] == list(DEVICES) == list(
        get_args(TrialIn.model_fields["device"].annotation))
    assert body["devices"] == [
        {"name": "virtual", "label": DEVICE_LABELS["virtual"], "speedups": list(VIRTUAL_SPEEDUPS)},
        {"name": "external", "label": DEVICE_LABELS["external"], "speedups": None}]
    assert body["devices"][0]["speedups"] == [1, 10, 100, 200]
    assert body["speedup"] == {"min": SPEEDUP_MIN, "max": SPEEDUP_MAX} == {"min": 0.1, "max": 200}
    assert body["answers"] == [{"value": a, "label": RESPONSE_LABELS[a]} for a in RESPONSES]
    assert [a["value"] for a in body["answers"]] == list(
        get_args(ResponseIn.model_fields["answer"].annotation)) == ["agree", "disagree", "unsure"]
    assert body["job_statuses"] == [
        {"status": s, "label": JOB_STATUS_LABELS[s], "final": s in JOB_FINAL_STATUSES}
        for s in JOB_STATUSES]
    assert body["session_kinds"] == [{"name": k, "label": SESSION_KIND_LABELS[k]}
                                     for k in SESSION_KINDS]
    fields = body["subject_fields"]
    assert fields["height_cm"] == {"min": 100, "min_exclusive": True, "max": 230,
                                   "max_exclusive": False}
    assert fields["weight_kg"] == {"min": 20, "min_exclusive": True, "max": 200,
                                   "max_exclusive": False}
    assert fields["age_years"] == {"min": 1, "min_exclusive": False, "max": 120,
                                   "max_exclusive": False}
    assert fields["sex"] == list(get_args(Sex)) and fields["sex_default"] == "unknown"
    assert fields["code_max_length"] == 64


def test_meta_subject_limits_are_the_ones_the_server_enforces(api_app) -> None:  # type: ignore[no-untyped-def]
    """A value just past a published limit is refused by the schema, one on it is not."""
    from pydantic import ValidationError

    from gaitloop.study.subject_schemas import SubjectIn

    with TestClient(api_app) as client:
        fields = client.get(f"{API}/meta").json()["subject_fields"]
    ok = {"code": "S-07", "height_cm": 170, "weight_kg": 70, "age_years": 40}
    for name in ("height_cm", "weight_kg", "age_years"):
        lim = fields[name]
        SubjectIn(**{**ok, name: lim["max"]})
        for bad in ([lim["min"]] if lim["min_exclusive"] else [lim["min"] - 1]) + [lim["max"] + 1]:
            try:
                SubjectIn(**{**ok, name: bad})
            except ValidationError:
                continue
            raise AssertionError(f"{name}={bad} accepted")
