"""Typed response models keep what the services build: no key dropped, none added, the same
values (a response model that forgot a key would silently cut it from the answer)."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.api.meta_endpoints import meta
from gaitloop.api.schemas import MetaOut
from gaitloop.db.models import ModelVersion
from gaitloop.exports import study_tables
from gaitloop.exports.schemas import AgreementOut, InterraterOut, Table7Out
from gaitloop.trials.view import trial_list, trial_state
from gaitloop.viz.demo import demo_model
from tests.api.conftest import API, new_subject


def _json(value: Any) -> Any:
    return json.loads(json.dumps(value))


def test_meta_keeps_every_key() -> None:
    built = _json(meta())
    assert MetaOut.model_validate(built).model_dump(mode="json") == built


@pytest.mark.parametrize(("build", "model"), [
    (study_tables.study_table7, Table7Out),
    (study_tables.response_agreement, AgreementOut),
    (study_tables.interrater, InterraterOut),
], ids=["table7", "agreement", "interrater"])
def test_study_tables_keep_every_key(db_session_factory: sessionmaker[Session],
                                     build: Callable[[Session], dict[str, Any]],
                                     model: type) -> None:
    with db_session_factory() as db:
        built = _json(build(db))
    assert model.model_validate(built).model_dump(mode="json") == built


def test_the_trial_state_keeps_every_key(client_as: Callable[[str], TestClient],
                                         db_session_factory: sessionmaker[Session]) -> None:
    trained, _ = demo_model()
    with db_session_factory() as db:
        db.add(ModelVersion(version=901, status="ready", active=True,
                            parameters=trained.to_dict(), hyperparameters=trained.hyper.to_dict()))
        db.commit()
    clin = client_as("clinician")
    subject = new_subject(clin)
    settings = {"hip_rom": 41.0, "hip_offset": 3.0, "knee_rom": 50.0, "knee_offset": 2.0,
                "speed": 2.0, "orthosis_speed": 0.6, "bws": 25.0}
    res = clin.post(f"{API}/trials", json={"subject_id": subject["id"], "device": "external",
                                           "initial_settings": settings})
    assert res.status_code == 201, res.text
    tid = res.json()["id"]
    with db_session_factory() as db:
        built, listed = _json(trial_state(db, tid)), _json(trial_list(db, subject["id"]))
    assert set(res.json()) == set(built)  # its times still carry the zone SQLite drops on reading
    assert clin.get(f"{API}/trials/{tid}").json() == built
    assert clin.get(f"{API}/trials", params={"subject_id": subject["id"]}).json() == listed
    assert set(built["steps"][0]) >= {"index", "recommendation", "applied_change"}
