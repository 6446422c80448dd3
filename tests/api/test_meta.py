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
