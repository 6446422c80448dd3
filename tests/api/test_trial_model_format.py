"""A stored model version whose forward bundle this release cannot read is refused at the start
of a trial, in words, instead of failing later inside the live engine."""

from __future__ import annotations

from collections.abc import Callable

from fastapi.testclient import TestClient
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.db.models import ModelVersion
from gaitloop.viz.demo import demo_model
from tests.api.conftest import API, new_subject

SETTINGS = {"hip_rom": 41.0, "hip_offset": 3.0, "knee_rom": 50.0, "knee_offset": 2.0,
            "speed": 2.0, "orthosis_speed": 0.6, "bws": 25.0}


def _model(factory: sessionmaker[Session], forward: dict | None, version: int) -> int:
    model, _ = demo_model()
    params = model.to_dict()
    if forward is not None:
        params["forward"] = forward
    with factory() as db:
        row = ModelVersion(version=version, status="ready", active=False, strategy="paper",
                           parameters=params, hyperparameters=model.hyper.to_dict())
        db.add(row)
        db.commit()
        return row.id


def test_an_outdated_forward_bundle_is_refused_at_start(
    client_as: Callable[[str], TestClient], db_session_factory: sessionmaker[Session]
) -> None:
    clin = client_as("clinician")
    subject = new_subject(clin)
    old = _model(db_session_factory, {"format": 1, "forward": {}}, 901)
    res = clin.post(f"{API}/trials", json={"subject_id": subject["id"], "device": "external",
                                           "initial_settings": SETTINGS, "model_id": old,
                                           "strategy": "paper"})
    assert res.status_code == 409, res.text
    err = res.json()["error"]
    assert err["code"] == "model_outdated" and err["field"] == "model_id"
    assert "model version 901" in err["message"] and "train a new version" in err["message"]
    # a readable version of the same model starts
    ok = _model(db_session_factory, None, 902)
    res = clin.post(f"{API}/trials", json={"subject_id": subject["id"], "device": "external",
                                           "initial_settings": SETTINGS, "model_id": ok,
                                           "strategy": "paper"})
    assert res.status_code == 201, res.text
