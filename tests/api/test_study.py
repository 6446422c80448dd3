"""Study routes on SQLite (and PostgreSQL when configured): Table VII, ✓/✗/? agreement and
inter-rater agreement recomputed independently from the exported CSV files equal the API's
numbers; evaluation job; replay; roles and filters."""

from __future__ import annotations

import csv
import io
import math
import zipfile
from collections import defaultdict

import numpy as np
import pytest
from fastapi import FastAPI
from sqlalchemy.orm import Session, sessionmaker

from gaitloop.core import agreement as ag
from gaitloop.core.trials import StepRecord, TrialRecord, table7
from gaitloop.runtime.jobs import execute
from tests.api.conftest import API
from tests.research.builders import build_study


class DeferredRunner:
    """Job runner for tests: runs submitted jobs when asked, on the test's own connection."""

    def __init__(self, factory: sessionmaker[Session]) -> None:
        self.factory, self.ids = factory, []

    def submit(self, job_id: int) -> None:
        self.ids.append(job_id)

    def run(self) -> None:
        while self.ids:
            execute(self.factory, self.ids.pop(0))

    def close(self) -> None:
        pass


@pytest.fixture
def study(api_app: FastAPI, db_session_factory: sessionmaker[Session]) -> dict:
    info = build_study(db_session_factory, n_subjects=3, seed=7)
    api_app.state.job_runner = DeferredRunner(db_session_factory)
    return info


def _csvs(client) -> dict[str, list[dict[str, str]]]:
    res = client.get(f"{API}/study/export")
    assert res.status_code == 200, res.text
    assert res.headers["content-type"] == "application/zip"
    zf = zipfile.ZipFile(io.BytesIO(res.content))
    csv.field_size_limit(max(csv.field_size_limit(), 1 << 24))  # models.csv holds the parameters
    return {n[:-4]: list(csv.DictReader(io.StringIO(zf.read(n).decode())))
            for n in zf.namelist() if n.endswith(".csv") and "/" not in n}


def _close(a, b) -> None:
    if isinstance(a, dict):
        assert set(a) == set(b), (set(a) ^ set(b))
        for k in a:
            _close(a[k], b[k])
    elif isinstance(a, float) or isinstance(b, float):
        if a is None or b is None or (isinstance(a, float) and math.isnan(a)):
            assert (a is None or math.isnan(a)) and (b is None or math.isnan(b)), (a, b)
        else:
            assert a == pytest.approx(b)
    else:
        assert a == b


def _nan_to_none(d):
    if isinstance(d, dict):
        return {k: _nan_to_none(v) for k, v in d.items()}
    return None if isinstance(d, float) and math.isnan(d) else d


def test_table7_and_agreement_equal_a_recomputation_from_the_export(study, client_as) -> None:
    client = client_as("researcher")
    t7 = client.get(f"{API}/study/table7").json()
    agr = client.get(f"{API}/study/agreement").json()
    tables = _csvs(client)
    trials = {r["trial"]: r for r in tables["trials"]}
    steps = defaultdict(list)
    for s in tables["trial_steps"]:
        steps[s["trial"]].append(s)
    records = []
    for tno, t in trials.items():
        if t["state"] != "finished":
            continue
        ordered = sorted(steps[tno], key=lambda s: int(s["index"]))
        records.append(TrialRecord(subject=t["subject"], strategy=t["strategy"], steps=tuple(
            StepRecord(ratings_sum=float(s["ratings_sum"]) if s["ratings_sum"] else None,
                       response=s["response"] or None,
                       algorithm_stop=s["algorithm_stop"] == "true",
                       therapist_physiological=s["therapist_physiological"] == "true",
                       setting=s["applied_setting"] or None,
                       direction=int(np.sign(float(s["applied_to"]) - float(s["applied_from"])))
                       if s["applied_setting"] else 0)
            for s in ordered)))
    assert t7["n_trials"] == len(records) == len(study["trials"])
    _close(_nan_to_none(table7(records)), t7["all"])
    for strategy in ("paper", "random"):
        _close(_nan_to_none(table7([r for r in records if r.strategy == strategy])),
               t7["strategies"][strategy])
    # ✓/✗/? per responder and per recommended setting, recounted from trial_steps.csv
    by_person = defaultdict(lambda: defaultdict(int))
    by_setting = defaultdict(lambda: defaultdict(int))
    for s in tables["trial_steps"]:
        if s["rec_stop"] == "":
            continue
        setting = "stop" if s["rec_stop"] == "true" else s["rec_setting"]
        answer = s["response"] or "no_response"
        by_setting[setting][answer] += 1
        if s["response"]:
            by_person[s["responder"]][answer] += 1
    got = agr["all"]
    assert {k: {a: n for a, n in v.items() if n} for k, v in got["by_setting"].items()} == \
        {k: dict(v) for k, v in by_setting.items()}
    assert {k: {a: n for a, n in v.items() if n} for k, v in got["by_therapist"].items()} == \
        {k: dict(v) for k, v in by_person.items()}
    assert sum(got["overall"].values()) == sum(sum(v.values()) for v in by_setting.values())
    # pseudonymous: no username anywhere in the export
    blob = repr(tables)
    assert "alice" not in blob and "carol" not in blob and "therapist" in blob


def test_interrater_equals_a_recomputation_from_ratings_csv(study, client_as) -> None:
    client = client_as("researcher")
    res = client.get(f"{API}/study/interrater", params={"n_boot": 50, "seed": 3})
    assert res.status_code == 200, res.text
    got = res.json()
    ratings = _csvs(client)["ratings"]
    by = defaultdict(dict)
    for r in ratings:
        by[(r["condition"], r["phase"])][r["rater"]] = int(r["rating"])
    raters = sorted({r["rater"] for r in ratings})
    assert got["raters"] == raters == ["P01", "P02"]
    for phase in ("HS", "MS", "TO", "MSW"):
        units = sorted((c for (c, p), v in by.items() if p == phase and len(v) >= 2), key=int)
        m = np.array([[by[(c, phase)][r] for c in units] for r in raters], dtype=float)
        want = got["phases"][phase]
        assert want["n_units"] == len(units) == got["n_conditions"]
        assert want["exact"] == pytest.approx(float(np.mean(m[0] == m[1])))
        assert want["alpha"] == pytest.approx(ag.krippendorff_alpha(m, "ordinal"))
        assert want["pairs"][0]["kappa"] == pytest.approx(ag.cohen_weighted_kappa(m[0], m[1]))
        lo, hi = want["alpha_ci"]
        assert lo <= want["alpha"] <= hi


def test_filters_and_roles(study, client_as, anon) -> None:
    client = client_as("researcher")
    one = client.get(f"{API}/study/table7", params={"subject": "S01"}).json()
    assert list(one["all"]["subjects"]) == ["S01"] and one["n_trials"] == 2
    assert client.get(f"{API}/study/table7", params={"kind": "data_collection"}).json()[
        "n_trials"] == 0
    early = client.get(f"{API}/study/table7", params={"date_to": "2026-03-05"}).json()
    assert early["n_trials"] == 0 and early["all"] is None
    res = client.get(f"{API}/study/table7", params={"kind": "nope"})
    assert res.status_code == 422 and res.json()["error"]["field"] == "kind"
    assert client.get(f"{API}/study/table7", params={"date_from": "x"}).status_code == 422
    for role in ("therapist", "clinician", "admin"):  # admins see no study data
        assert client_as(role).get(f"{API}/study/table7").status_code == 403
        assert client_as(role).get(f"{API}/study/export").status_code == 403
        assert client_as(role).get(f"{API}/study/agreement").status_code == 403
    assert anon.get(f"{API}/study/interrater").status_code == 401
    exported = _csvs(client)
    sub = client.get(f"{API}/study/export", params={"subject": "S02", "kind": "closed_loop"})
    zf = zipfile.ZipFile(io.BytesIO(sub.content))
    sessions = list(csv.DictReader(io.StringIO(zf.read("sessions.csv").decode())))
    assert {s["subject"] for s in sessions} == {"S02"}
    assert {s["kind"] for s in sessions} == {"closed_loop"}
    assert len(sessions) < len(exported["sessions"])


def test_evaluate_job_and_replay(study, client_as, api_app: FastAPI) -> None:
    client = client_as("researcher")
    res = client.post(f"{API}/study/evaluate", json={"splits": 2, "levels": [2]})
    assert res.status_code == 202, res.text
    job_id = res.json()["id"]
    api_app.state.job_runner.run()
    job = client.get(f"{API}/jobs/{job_id}").json()
    assert job["status"] == "succeeded", job
    result = job["result"]
    assert result["model"]["id"] == study["model_id"] and result["splits"] == 2
    assert set(result["table3"]["2"]) >= {"HS", "MS", "TO", "MSW", "overall"}
    assert "overall" in result["table4"] and "overall" in result["table5"]["2"]
    assert client.post(f"{API}/study/evaluate", json={"model_id": 9999}).status_code == 404
    assert client_as("clinician").post(f"{API}/study/evaluate", json={}).status_code == 403
    # replaying the very model (and strategy) that recommended reproduces the paper trials' log
    same = client.post(f"{API}/study/replay", json={"model_id": study["model_id"],
                                                   "strategy": "paper"}).json()
    paper_steps = [s for s in same["steps"] if s["logged"]["model_version"] is not None]
    assert same["n_steps"] == len(paper_steps) > 0
    for tid, v in same["by_trial"].items():
        trial_steps = [s for s in same["steps"] if str(s["trial"]) == tid]
        assert v["n"] == len(trial_steps)
    paper_trials = {s["trial"] for s in same["steps"]} & set(study["trials"][0::2])
    assert paper_trials
    assert all(s["same"] for s in same["steps"] if s["trial"] in paper_trials)
    assert sum(v["n"] for v in same["by_response"].values()) == same["n_steps"]
    res = client.post(f"{API}/study/replay", json={"model_id": 9999})
    assert res.status_code == 404


def test_json_export_and_report(study, client_as) -> None:
    client = client_as("researcher")
    res = client.get(f"{API}/study/export", params={"format": "json"})
    assert res.status_code == 200
    body = res.json()
    assert len(body["tables"]["trials"]) == len(study["trials"])
    report = client.get(f"{API}/study/report", params={"n_boot": 20})
    assert report.status_code == 200 and report.headers["content-type"].startswith("text/html")
    html = report.text
    assert "Table VII" in html and html.count("class='timeline'") == len(study["trials"])
    assert "alice" not in html
