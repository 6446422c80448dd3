"""Study import from a manifest against ``gaitloop import package`` of the same data, side by side.

    .venv/bin/python bench/bench_study_import.py                 # 16 subjects × 32 conditions
    .venv/bin/python bench/bench_study_import.py --subjects 2    # a quick look

A simulated data collection with raw recordings (``gaitloop simulate study --raw``: 75 s at
200 Hz per condition, two raters) is written as a manifest folder; then, each into a new SQLite
database:

* ``manifest_cli``: ``gaitloop import study --manifest manifest.csv`` (in-process command);
* ``manifest_api``: the researcher UI's path, the zip posted to ``POST /study/imports`` and its
  job run to the end (in-process app, the job in this process);
* ``package_cli``: ``gaitloop import package`` of the data package that ``gaitloop export
  --signals`` writes from the first database (the same conditions, signals and ratings);
* ``package_as_manifest``: ``gaitloop import study --manifest package.zip``.

Prints one JSON line with the seconds of each and the ratios to ``package_cli``.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

from typer.testing import CliRunner

from gaitloop.cli import app
from gaitloop.core.settings import FIXED_SETTINGS, SETTING_KEYS
from gaitloop.db import migrate

PHASES = ("HS", "MS", "TO", "MSW")


def _manifest_from_simulation(sim: Path) -> Path:
    """manifest.csv next to the simulated study's tables (recordings in ``recordings/``)."""
    subjects = {r["subject"]: r for r in csv.DictReader((sim / "subjects.csv").open())}
    ratings: dict[str, dict[str, str]] = {}
    raters: set[str] = set()
    for r in csv.DictReader((sim / "ratings.csv").open()):
        ratings.setdefault(r["condition"], {})[f"rating.{r['rater']}.{r['phase']}"] = r["rating"]
        raters.add(r["rater"])
    fixed = [s.key for s in FIXED_SETTINGS]
    header = ["subject", "session", "condition", "label", *SETTING_KEYS, *fixed, "recording",
              "height_cm", "weight_kg", "age_years", "sex", *[f"ipg.{k}" for k in SETTING_KEYS],
              *[f"rating.{r}.{p}" for r in sorted(raters) for p in PHASES]]
    out = io.StringIO()
    writer = csv.DictWriter(out, header, lineterminator="\n")
    writer.writeheader()
    for c in csv.DictReader((sim / "conditions.csv").open()):
        s = subjects[c["subject"]]
        writer.writerow({
            "subject": c["subject"], "session": "collection", "condition": c["set_index"],
            "label": c["set_group"], **{k: c[k] for k in (*SETTING_KEYS, *fixed)},
            "recording": f"recordings/{c['condition'].replace('/', '_')}.csv",
            "height_cm": round(float(s["height_m"]) * 100, 1), "weight_kg": s["mass_kg"],
            "age_years": s["age_y"], "sex": s["sex"],
            **{f"ipg.{k}": s[f"ipg_{k}"] for k in SETTING_KEYS}, **ratings[c["condition"]]})
    path = sim / "manifest.csv"
    path.write_text(out.getvalue())
    return path


def _fresh(tmp: Path, name: str) -> str:
    url = f"sqlite:///{tmp / f'{name}.db'}"
    migrate.upgrade(url)
    return url


def _timed_cli(*args: str) -> tuple[float, str]:
    t0 = time.perf_counter()
    res = CliRunner().invoke(app, list(args))
    if res.exit_code != 0:
        raise SystemExit(res.output[-2000:])
    return time.perf_counter() - t0, res.output


def _timed_api(url: str, data: bytes) -> float:
    from fastapi.testclient import TestClient

    from gaitloop.accounts.users import create_user
    from gaitloop.api.app import create_app
    from gaitloop.config import AppSettings
    from gaitloop.db.engine import make_session_factory
    from gaitloop.runtime.jobs import execute

    api = create_app(AppSettings(database_url=url, secret_key="bench-" + "x" * 40))
    factory = make_session_factory(api.state.engine)
    with factory.begin() as db:
        create_user(db, username="bench-researcher", role="researcher",
                    password="bench password 2026")

    class AfterRequestRunner:  # runs the job in this process once the request has answered
        def __init__(self) -> None:
            self.ids: list[int] = []

        def submit(self, job_id: int) -> None:
            self.ids.append(job_id)

        def close(self) -> None:
            pass

    jobs = api.state.job_runner = AfterRequestRunner()
    client = TestClient(api, base_url="http://testserver")
    login = client.post("/api/v1/auth/login", json={"username": "bench-researcher",
                                                    "password": "bench password 2026"})
    client.headers["X-CSRF-Token"] = login.json()["csrf_token"]
    t0 = time.perf_counter()
    res = client.post("/api/v1/study/imports", content=data,
                      headers={"Content-Type": "application/zip"})
    for job_id in jobs.ids:
        execute(factory, job_id)
    state = client.get(f"/api/v1/study/imports/{res.json()['id']}").json()
    seconds = time.perf_counter() - t0
    if state["status"] != "imported":
        raise SystemExit(json.dumps(state)[:2000])
    return seconds


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subjects", type=int, default=16)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="gaitloop-bench-import-") as d:
        tmp = Path(d)
        sim = tmp / "study"
        done = subprocess.run([sys.executable, "-m", "gaitloop", "simulate", "study",
                               "--subjects", str(args.subjects), "--seed", str(args.seed), "--raw",
                               "--out", str(sim)], capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise SystemExit(done.stderr[-2000:])
        manifest = _manifest_from_simulation(sim)
        n_conditions = sum(1 for _ in (sim / "conditions.csv").open()) - 1
        out: dict[str, object] = {"subjects": args.subjects, "conditions": n_conditions}
        first = _fresh(tmp, "manifest_cli")
        out["manifest_cli_s"], printed = _timed_cli("import", "study", "--manifest",
                                                    str(manifest), "--database", first, "--json")
        out["manifest_write_transaction_s"] = json.loads(
            printed.strip().splitlines()[-1])["write_seconds"]
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.write(manifest, "manifest.csv")
            for p in sorted((sim / "recordings").iterdir()):
                zf.write(p, f"recordings/{p.name}")
        out["zip_mib"] = round(buf.tell() / 2**20, 1)
        out["manifest_api_s"] = _timed_api(_fresh(tmp, "manifest_api"), buf.getvalue())
        package = tmp / "package.zip"
        _timed_cli("export", "--out", str(package), "--signals", "--database", first)
        out["package_cli_s"], _ = _timed_cli("import", "package", str(package), "--database",
                                          _fresh(tmp, "package_cli"))
        out["package_as_manifest_s"], _ = _timed_cli("import", "study", "--manifest", str(package),
                                                  "--database", _fresh(tmp, "package_manifest"))
        base = float(out["package_cli_s"])  # type: ignore[arg-type]
        for key in ("manifest_cli_s", "manifest_api_s", "package_as_manifest_s"):
            out[key] = round(float(out[key]), 2)  # type: ignore[arg-type]
            out[key.replace("_s", "_ratio")] = round(float(out[key]) / base, 2)  # type: ignore[arg-type]
        out["package_cli_s"] = round(base, 2)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
