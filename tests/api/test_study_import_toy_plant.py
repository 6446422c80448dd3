"""A study from a plant that is not gaitloop's goes in through the study import and the API: the
120 Hz toy robot of tests/unit/test_runner_toy.py walks Table VIII-like deviations with
continuous body-weight support, its recordings are written as JSON files, rated by two raters
with their own thresholds, uploaded as a zip to ``POST /study/imports``; the training data the
product then reads from the database equals the data set built from the plant directly."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.core.features import extract_features
from gaitloop.learning.datasets import load_training_data
from gaitloop.library import SETTING_KEYS, SETTINGS, Dataset, train
from tests.api.conftest import API
from tests.api.study_manifest_helpers import PHASES, write_study, zip_folder
from tests.api.test_study import DeferredRunner
from tests.unit.test_runner_toy import SKIP_S, WALK_S, BentPlant, MaxRater

PREFERRED = {"TOY-01": [41.0, 3.0, 56.0, 3.0, 1.8, 0.55, 27.3],
             "TOY-02": [38.0, 2.0, 59.0, 2.0, 2.1, 0.60, 31.7]}
BODY = {"TOY-01": (172.0, 70.0), "TOY-02": (181.0, 83.5)}


def _deviations(rng: np.random.Generator, n: int) -> list[np.ndarray]:
    """Set 1 the preferred settings, then 1–2 settings moved by 1–3 steps (BWS by 0.1-kg values
    too: 1.3 kg, 4.2 kg…)."""
    out = [np.zeros(7)]
    for _ in range(n - 1):
        d = np.zeros(7)
        for k in rng.choice(7, size=int(rng.integers(1, 3)), replace=False):
            d[k] = rng.integers(1, 4) * rng.choice([-1, 1]) * SETTINGS[k].step
        if d[6] == 0 and rng.random() < 0.5:
            d[6] = round(float(rng.uniform(-4.5, 4.5)), 1)
        out.append(d)
    return out


def _toy_study(folder):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(19)
    rows, files, direct = [], {}, []
    for code, preferred in PREFERRED.items():
        plant = BentPlant(np.array(preferred), seed=len(rows))
        raters = {"R1": MaxRater(np.array(preferred), seed=1),
                  "R2": MaxRater(np.array(preferred), seed=2, noise=0.3)}
        for j, d in enumerate(_deviations(rng, 12), start=1):
            s = np.array([spec.quantise(v) for spec, v in zip(SETTINGS, np.array(preferred) + d,
                                                              strict=True)])
            rec = plant.walk(s, WALK_S)
            name = f"{code}/{j:02d}.json"
            files[name] = json.dumps({"sample_rate": rec.sample_rate,
                                      "channels": {k: v.tolist() for k, v in rec.channels.items()}})
            row = {"subject": code, "session": "toy visit", "condition": j,
                   **dict(zip(SETTING_KEYS, s.tolist(), strict=True)), "recording": name,
                   "transient_s": SKIP_S}
            if j == 1:
                height, weight = BODY[code]
                row.update({"height_cm": height, "weight_kg": weight, "age_years": 50,
                            **{f"ipg.{k}": v for k, v in zip(SETTING_KEYS, preferred, strict=True)}})
            x = extract_features(rec, SKIP_S).mean_legs()
            for rater_name, rater in raters.items():
                r = rater.rate(s)
                row.update({f"rating.{rater_name}.{p}": int(v) for p, v in zip(PHASES, r, strict=True)})
                direct.append((code, j, rater_name, s, x, r))
            rows.append(row)
    write_study(folder, rows, files)
    return direct


def test_a_toy_plant_study_goes_in_through_the_api_and_trains(api_app, client_as, db_session_factory: sessionmaker[Session], tmp_path) -> None:  # type: ignore[no-untyped-def]
    direct = _toy_study(tmp_path / "toy")
    runner = api_app.state.job_runner = DeferredRunner(db_session_factory)
    researcher = client_as("researcher")
    res = researcher.post(f"{API}/study/imports", content=zip_folder(tmp_path / "toy"),
                          params={"filename": "toy.zip"}, headers={"Content-Type": "application/zip"})
    assert res.status_code == 202, res.text
    runner.run()
    state = researcher.get(f"{API}/study/imports/{res.json()['id']}").json()
    assert state["status"] == "imported", state
    assert state["summary"]["conditions"] == 24 and state["summary"]["ratings"] == 24 * 2 * 4
    with db_session_factory() as db:
        stored, _ = load_training_data(db)
    mine = np.isin(stored.subject, list(PREFERRED))
    assert int(mine.sum()) == len(direct)
    expected = Dataset.from_arrays(
        features=np.stack([x for *_, x, _ in direct]), settings=np.stack([s for *_, s, _, _ in direct]),
        ratings=np.stack([r for *_, r in direct]), subject=[c for c, *_ in direct],
        condition=[f"{c}/{j}" for c, j, *_ in direct], rater=[n for _, _, n, *_ in direct],
        physiological={c: np.array(p) for c, p in PREFERRED.items()})
    order = np.lexsort((stored.rater[mine], stored.settings[mine][:, 6], stored.settings[mine][:, 0],
                        stored.subject[mine]))
    want = np.lexsort((expected.rater, expected.settings[:, 6], expected.settings[:, 0],
                       expected.subject))
    assert np.allclose(stored.settings[mine][order], expected.settings[want])
    assert (stored.ratings[mine][order] == expected.ratings[want]).all()
    # float32 storage of the signals: features agree to float32 precision
    assert np.allclose(stored.features[mine][order], expected.features[want], rtol=1e-4, atol=1e-6)
    bws = stored.settings[mine][:, 6]
    assert any(abs(v - 5 * round(v / 5)) > 0.05 for v in bws)  # off the 5-kg grid, kept
    # the imported study trains like the plant's own data set
    from_db, from_plant = train(stored.subset(mine)), train(expected)
    for phase, metrics in from_plant.metrics.items():
        assert from_db.metrics[phase]["train_accuracy"] == pytest.approx(
            metrics["train_accuracy"], abs=0.05), phase
