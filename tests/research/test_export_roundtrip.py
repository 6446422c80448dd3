"""The study export: a valid Frictionless Data Package that round-trips through an empty
database (``gaitloop export`` → ``gaitloop import`` → ``gaitloop export`` gives identical tables),
readable as the tidy study format, with Eurobench-style signal files; the CLI's study numbers
equal the service's."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import pytest
from typer.testing import CliRunner

from gaitloop.cli import app
from gaitloop.db import migrate
from gaitloop.db.engine import make_engine, make_session_factory
from gaitloop.exports import study_tables as study_service
from gaitloop.exports.study_export import TABLE_ORDER
from tests.research.builders import build_study

runner = CliRunner()


def _db(path: Path) -> str:
    url = f"sqlite:///{path}"
    migrate.upgrade(url)
    return url


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> dict:
    tmp = tmp_path_factory.mktemp("research")
    url = _db(tmp / "source.db")
    engine = make_engine(url)
    info = build_study(make_session_factory(engine), n_subjects=2, seed=11)
    engine.dispose()
    return {"url": url, "tmp": tmp, **info}


def _cli(*args: str) -> str:
    res = runner.invoke(app, list(args))
    assert res.exit_code == 0, res.output
    return res.output


def _tables(zip_path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(zip_path) as zf:
        return {n: zf.read(n) for n in zf.namelist() if n != "datapackage.json"}


def test_export_validates_and_round_trips_through_an_empty_database(source: dict) -> None:
    tmp = source["tmp"]
    first = tmp / "first.zip"
    out = json.loads(_cli("export", "--out", str(first), "--signals", "--json",
                          "--database", source["url"]))
    assert out["trials"] == len(source["trials"]) and out["subjects"] == 2
    # Frictionless: every table has a schema, and all rows satisfy it (types, enums, keys)
    frictionless = pytest.importorskip("frictionless")
    unpacked = tmp / "unpacked"
    with zipfile.ZipFile(first) as zf:
        zf.extractall(unpacked)
        meta = json.loads(zf.read("datapackage.json"))
    report = frictionless.validate(unpacked / "datapackage.json")
    assert report.valid, report.flatten(["rowNumber", "fieldName", "type", "message"])[:5]
    names = [r["name"] for r in meta["resources"]]
    assert names[:len(TABLE_ORDER)] == list(TABLE_ORDER)
    # every signal file is a resource with its schema, and the validator checked every resource
    signal_resources = {r["path"]: r for r in meta["resources"][len(TABLE_ORDER):]}
    assert sorted(signal_resources) == sorted(meta["gaitloop"]["signals"])
    assert len(report.tasks) == len(meta["resources"]) and all(t.valid for t in report.tasks)
    checked = {t.name: t.stats["rows"] for t in report.tasks}
    assert all(checked[r["name"]] > 0 for r in signal_resources.values())
    one = next(iter(signal_resources.values()))
    assert {k: one["schema"]["fields"][0][k] for k in ("name", "type", "unit")} == {
        "name": "time", "type": "number", "unit": "s"}
    for r in meta["resources"]:
        for f in r["schema"]["fields"]:
            assert f["description"] and f["type"]
    units = {f["name"]: f.get("unit") for r in meta["resources"] for f in r["schema"]["fields"]}
    assert units["knee_rom"] == "deg" and units["speed"] == "km/h" and units["height_m"] == "m"
    # Eurobench-style signals: semicolon CSV, header then units row
    sig = meta["gaitloop"]["signals"]
    assert sig, "signal files listed"
    lines = (unpacked / sig[0]).read_text().splitlines()
    assert lines[0].startswith("time;") and lines[1].startswith("s;") and "rad" in lines[1]
    # import into an empty database, export again: identical tables and signal files
    target = _db(tmp / "target.db")
    counts = json.loads(_cli("import", "package", str(first), "--json", "--database", target))
    assert counts["signals"] == len(sig)
    second = tmp / "second.zip"
    _cli("export", "--out", str(second), "--signals", "--database", target)
    a, b = _tables(first), _tables(second)
    assert sorted(a) == sorted(b)
    for name in a:
        assert a[name] == b[name], name
    # a second import is refused: the database is no longer empty
    res = runner.invoke(app, ["import", "package", str(first), "--database", target])
    assert res.exit_code == 1 and "not empty" in res.output


def test_export_reads_as_the_tidy_study_format(source: dict) -> None:
    from gaitloop.formats.tidy import read_tidy, tidy_arrays

    tmp = source["tmp"]
    path = tmp / "tidy.zip"
    _cli("export", "--out", str(path), "--kind", "data_collection", "--database", source["url"])
    with zipfile.ZipFile(path) as zf:
        zf.extractall(tmp / "tidy")
    arrays = tidy_arrays(read_tidy(tmp / "tidy"))
    # 2 subjects × 32 Table VIII conditions × 2 raters
    assert arrays["features"].shape == (2 * 32 * 2, 4, 12)
    assert sorted(arrays["physiological"]) == ["S01", "S02"]


def test_cli_numbers_equal_the_service_and_json_export(source: dict) -> None:
    engine = make_engine(source["url"])
    with make_session_factory(engine)() as db:
        t7 = study_service.study_table7(db)
        agr = study_service.response_agreement(db)
        ir = study_service.interrater(db, n_boot=30)
    engine.dispose()
    assert json.loads(_cli("study", "table7", "--json", "--database", source["url"])) == t7
    assert json.loads(_cli("study", "agreement", "--json", "--database", source["url"])) == agr
    got = json.loads(_cli("study", "interrater", "--json", "--n-boot", "30",
                          "--database", source["url"]))
    assert got == ir
    text = _cli("study", "table7", "--database", source["url"])
    assert "overall" in text and "paper" in text
    js = source["tmp"] / "study.json"
    _cli("export", "--out", str(js), "--database", source["url"])
    body = json.loads(js.read_text())
    assert set(body["tables"]) == set(TABLE_ORDER)
    rep = source["tmp"] / "report.html"
    _cli("study", "report", "--out", str(rep), "--n-boot", "10", "--database", source["url"])
    assert rep.read_text().count("<svg class='timeline'") == len(source["trials"])
    replay = json.loads(_cli("study", "replay", "--model-id", str(source["model_id"]),
                             "--strategy", "paper", "--json", "--database", source["url"]))
    assert replay["n_steps"] > 0
    ev = json.loads(_cli("study", "evaluate", "--splits", "2", "--levels", "2", "--json",
                         "--database", source["url"]))
    assert ev["splits"] == 2 and "overall" in ev["table4"]

