"""``gaitloop study table7 | agreement | interrater | evaluate | replay | report``,
``gaitloop export`` and ``gaitloop import``.

The numbers are the API's (same service functions, same JSON with ``--json``). The database is
``GAITLOOP_DATABASE_URL`` (or ``--database``). Heavy imports happen inside the commands.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import typer

study_app = typer.Typer(name="study", help="Study tables, agreement, evaluation, replay, report.",
                        no_args_is_help=True)

_DB = typer.Option(None, "--database", help="database URL (default: GAITLOOP_DATABASE_URL)")
_FROM = typer.Option(None, "--from", help="sessions started on/after (ISO date)")
_TO = typer.Option(None, "--to", help="sessions started on/before (ISO date)")
_KIND = typer.Option(None, "--kind", help="data_collection | closed_loop")
_SUBJ = typer.Option(None, "--subject", help="subject code (repeatable)")
_JSON = typer.Option(False, "--json", help="machine-readable JSON on stdout")


@contextmanager
def _factory(database: str | None) -> Iterator[Any]:
    from gaitloop.config import get_settings
    from gaitloop.db import make_engine, make_session_factory

    url = database or get_settings().database_url
    _require_schema(url)
    engine = make_engine(url)
    try:
        yield make_session_factory(engine)
    finally:
        engine.dispose()


def _require_schema(url: str) -> None:
    """Exit with a one-line message (code 2) unless the database is migrated to the head."""
    from sqlalchemy.engine import make_url

    from gaitloop.db import migrate
    from gaitloop.db.engine import sqlite_path

    path = sqlite_path(url)
    if path is not None and not path.exists():  # do not leave an empty file behind a typo
        typer.echo(f"no database at {path}: create it with `gaitloop db upgrade --database "
                   f"{url}`", err=True)
        raise typer.Exit(2)
    current, head = migrate.current_revision(url), migrate.head_revision()
    if current != head:
        shown = make_url(url).render_as_string(hide_password=True)
        state = "has no schema" if current is None else f"is at revision {current}, not {head}"
        typer.echo(f"the database {shown} {state}: run `gaitloop db upgrade --database "
                   f"{shown}` first", err=True)
        raise typer.Exit(2)


def _filter(date_from: str | None, date_to: str | None, kind: str | None,
            subject: list[str] | None):  # type: ignore[no-untyped-def]
    from gaitloop.exports.study_tables import FilterError, parse_filter

    try:
        return parse_filter(date_from, date_to, kind, subject)
    except FilterError as exc:
        raise typer.BadParameter(exc.message, param_hint=exc.field) from None


def _echo(obj: Any) -> None:
    typer.echo(json.dumps(obj, indent=1, ensure_ascii=False))


def _pct(v: float | None) -> str:
    return "–" if v is None else f"{v:.0f} %"


def _num(v: float | None) -> str:
    return "–" if v is None else f"{v:.1f}"


def _num2(v: float | None) -> str:
    return "–" if v is None else f"{v:.2f}"


@study_app.command("table7")
def table7_cmd(database: str | None = _DB, date_from: str | None = _FROM,
               date_to: str | None = _TO, kind: str | None = _KIND,
               subject: list[str] | None = _SUBJ, as_json: bool = _JSON) -> None:
    """Table VII (per subject and overall) from logged, finished trials; also per strategy."""
    from gaitloop.exports.study_tables import study_table7

    with _factory(database) as f, f() as db:
        out = study_table7(db, _filter(date_from, date_to, kind, subject))
    if as_json:
        _echo(out)
        return
    if out["all"] is None:
        typer.echo("no finished trials")
        return
    for name, t in [("all", out["all"]), *out["strategies"].items()]:
        typer.echo(f"\n{name}\n{'subject':<12}{'trials':>7}{'APT':>6}{'improved':>10}"
                   f"{'not degr.':>10}{'✓':>4}{'✗':>4}{'?':>4}")
        for code, r in [*t["subjects"].items(), ("overall", t["overall"])]:
            typer.echo(f"{code:<12}{r['trials']:>7}{_num(r['apt']):>6}{_pct(r['improved']):>10}"
                       f"{_pct(r['not_degraded']):>10}{r['agree']:>4}{r['disagree']:>4}"
                       f"{r['unsure']:>4}")


@study_app.command("agreement")
def agreement_cmd(database: str | None = _DB, date_from: str | None = _FROM,
                  date_to: str | None = _TO, kind: str | None = _KIND,
                  subject: list[str] | None = _SUBJ, as_json: bool = _JSON) -> None:
    """✓/✗/? answers per therapist and per recommended setting, overall and per strategy."""
    from gaitloop.exports.study_tables import response_agreement

    with _factory(database) as f, f() as db:
        out = response_agreement(db, _filter(date_from, date_to, kind, subject))
    if as_json:
        _echo(out)
        return
    overall = out["all"]["overall"]
    if not any(overall[k] for k in ("agree", "disagree", "unsure")):
        unanswered = overall["no_response"]
        typer.echo(f"no answers logged yet ({out['n_trials']} finished trials, "
                   f"{unanswered} recommendations without an answer)")
        return
    for name, g in [("all", out["all"]), *out["strategies"].items()]:
        typer.echo(f"\n{name}")
        for label, rows in (("therapist", g["by_therapist"]), ("setting", g["by_setting"])):
            for k, c in rows.items():
                typer.echo(f"  {label} {k:<16} ✓ {c['agree']:>3}  ✗ {c['disagree']:>3}  "
                           f"? {c['unsure']:>3}  – {c['no_response']:>3}")


@study_app.command("interrater")
def interrater_cmd(database: str | None = _DB, date_from: str | None = _FROM,
                   date_to: str | None = _TO, kind: str | None = _KIND,
                   subject: list[str] | None = _SUBJ,
                   n_boot: int = typer.Option(1000, "--n-boot", min=0),
                   seed: int = typer.Option(0, "--seed"), as_json: bool = _JSON) -> None:
    """Inter-rater agreement per phase: exact, weighted κ (pairs), ordinal α, bootstrap CIs."""
    from gaitloop.exports.study_tables import interrater

    with _factory(database) as f, f() as db:
        out = interrater(db, _filter(date_from, date_to, kind, subject), n_boot=n_boot,
                         seed=seed)
    if as_json:
        _echo(out)
        return
    if not out.get("pooled"):
        typer.echo("no condition rated by two or more raters")
        return
    typer.echo(f"{out['n_conditions']} conditions, raters {', '.join(out['raters'])}")
    for phase, s in [*out["phases"].items(), ("all", out["pooled"])]:
        a = s["alpha_ci"]
        exact = None if s["exact"] is None else 100 * s["exact"]
        typer.echo(f"  {phase:<4} exact {_num(exact)} %  α {_num2(s['alpha'])} "
                   f"[{_num2(a[0])}, {_num2(a[1])}]  " + "  ".join(
                       f"κ {'–'.join(p['raters'])} {_num2(p['kappa'])}" for p in s["pairs"]))


@study_app.command("evaluate")
def evaluate_cmd(database: str | None = _DB,
                 model_id: int | None = typer.Option(None, "--model-id",
                                                     help="default: the active model"),
                 splits: int = typer.Option(20, "--splits", min=2),
                 seed: int = typer.Option(0, "--seed"),
                 levels: str = typer.Option("3,2", "--levels"),
                 workers: int = typer.Option(1, "--workers", min=1),
                 as_json: bool = _JSON) -> None:
    """Tables III–V by cross-validation on a model version's training data (in this process)."""
    from tqdm import tqdm

    from gaitloop.learning.evaluation_job import EvaluationError, run_evaluation

    params = {"model_id": model_id, "splits": splits, "seed": seed, "workers": workers,
              "levels": [int(v) for v in levels.split(",")]}
    with _factory(database) as f, tqdm(total=100, disable=as_json, unit="%") as bar:
        def progress(fraction: float, message: str = "") -> None:
            bar.n = round(100 * fraction)
            bar.set_description(message[:40])
            bar.refresh()

        try:
            out = run_evaluation(f, params, progress)
        except EvaluationError as exc:
            raise typer.BadParameter(str(exc), param_hint="--model-id") from None
    if as_json:
        _echo(out)
        return
    typer.echo(f"model v{out['model']['version']}: {out['splits']} splits, "
               f"{out['n_rows']} rows")
    for lv, t in out["table3"].items():
        o = t["overall"]
        typer.echo(f"Table III S={lv} overall: Δr31 {o['31']['mean']:.2f}  Δr32 "
                   f"{o['32']['mean']:.2f}  Δr21 {o['21']['mean']:.2f}")
    typer.echo(f"Table IV overall ē: {out['table4']['overall']['mean']:.4f}")
    for lv, t in out["table5"].items():
        o = t["overall"]
        typer.echo(f"Table V S={lv} overall: C1 {o['C1']['mean']:.1f} %  C2 {o['C2']['mean']:.1f}"
                   f" %  C3 {o['C3']['mean']:.1f} %")


@study_app.command("replay")
def replay_cmd(model_id: int = typer.Option(..., "--model-id"), database: str | None = _DB,
               strategy: str | None = typer.Option(None, "--strategy"),
               date_from: str | None = _FROM, date_to: str | None = _TO,
               subject: list[str] | None = _SUBJ, as_json: bool = _JSON) -> None:
    """What another model version would have recommended at each logged step."""
    from gaitloop.trials.replay import ReplayError, replay

    with _factory(database) as f, f() as db:
        try:
            out = replay(db, model_id, strategy, _filter(date_from, date_to, None, subject))
        except ReplayError as exc:
            raise typer.BadParameter(exc.message, param_hint="--model-id") from None
    if as_json:
        _echo(out)
        return
    typer.echo(f"model v{out['model']['version']} ({out['strategy']}) over {out['n_steps']} "
               f"logged steps of {out['n_trials']} trials: same as logged {out['same']} "
               f"({_pct(out['same_pct'])})")
    for k, v in out["by_response"].items():
        typer.echo(f"  logged answer {k:<12} {v['n']:>4} steps, same {_pct(v['same_pct'])}")


@study_app.command("report")
def report_cmd(out: Path = typer.Option(..., "--out", help="HTML file to write"),
               database: str | None = _DB, date_from: str | None = _FROM,
               date_to: str | None = _TO, kind: str | None = _KIND,
               subject: list[str] | None = _SUBJ,
               n_boot: int = typer.Option(200, "--n-boot", min=0)) -> None:
    """A printable HTML report: tables and one Fig. 6-style timeline per trial."""
    from gaitloop.exports.report import render_report

    with _factory(database) as f, f() as db:
        html = render_report(db, _filter(date_from, date_to, kind, subject), n_boot=n_boot)
    out.write_text(html, encoding="utf-8")
    typer.echo(f"wrote {out}")


def export_cmd(out: Path = typer.Option(..., "--out", help="zip (data package) or .json file"),
               database: str | None = _DB, date_from: str | None = _FROM,
               date_to: str | None = _TO, kind: str | None = _KIND,
               subject: list[str] | None = _SUBJ,
               fmt: str | None = typer.Option(None, "--format",
                                              help="zip | json (default: from the suffix)"),
               signals: bool = typer.Option(False, "--signals/--no-signals",
                                            help="include per-condition signal files (zip)"),
               as_json: bool = _JSON) -> None:
    """Export the study: a Frictionless Data Package zip (tidy CSVs + datapackage.json), or JSON."""
    from gaitloop.exports import study_export as exports
    from gaitloop.runtime import audit

    kind_ = fmt or ("json" if out.suffix.lower() == ".json" else "zip")
    if kind_ not in ("zip", "json"):
        raise typer.BadParameter("zip or json", param_hint="--format")
    with _factory(database) as f, f.begin() as db:
        flt = _filter(date_from, date_to, kind, subject)
        tables = exports.collect(db, flt)
        if kind_ == "json":
            out.write_text(exports.to_json(tables), encoding="utf-8")
        else:
            with out.open("wb") as fh:
                exports.write_zip(db, tables, fh, signals=signals)
        audit.record(db, "cli", "study.export", "study", None, None,
                     {"format": kind_, "signals": signals, **flt.to_dict()})
    summary = {"out": str(out), "format": kind_, **{k: len(v) for k, v in tables.rows.items()}}
    typer.echo(json.dumps(summary) if as_json else f"wrote {out}")


import_app = typer.Typer(name="import", help="Bring a study into the database: a manifest of "
                         "conditions and recordings, or a gaitloop data package.",
                         no_args_is_help=True)


@import_app.command("study")
def import_study_cmd(
    manifest: Path = typer.Option(..., "--manifest", exists=True, dir_okay=False,
                                  help="manifest.csv (files relative to it) or a zip holding "
                                       "manifest.csv and the recordings"),
    rater: list[str] | None = typer.Option(None, "--rater", metavar="NAME=USERNAME",
                                           help="rate as an existing account (repeatable); "
                                                "other raters become pseudonymous rater codes"),
    database: str | None = _DB, as_json: bool = _JSON,
) -> None:
    """Import a study collected elsewhere from a manifest, all or nothing; re-importing the same
    manifest and files changes nothing."""
    from gaitloop.cli.progress import progress_bar
    from gaitloop.db.engine import read_only
    from gaitloop.runtime.audit import NamedActor
    from gaitloop.study.import_sources import source_from_path
    from gaitloop.study.manifest_import import StudyImportError, check_import, write_import

    raters: dict[str, str] = {}
    for item in rater or []:
        name, sep, username = item.partition("=")
        if not sep or not name or not username:
            raise typer.BadParameter(f"{item!r}: write NAME=USERNAME", param_hint="--rater")
        raters[name] = username
    with _factory(database) as f, progress_bar(100, "import", "%", not as_json) as bar:
        def progress(fraction: float, message: str) -> None:
            bar.n = round(100 * fraction)
            bar.set_description_str(message, refresh=True)

        try:
            source = source_from_path(manifest)
            with read_only(f) as db:  # pass 1 reads only: a server on the database goes on
                plan = check_import(db, source, raters=raters, progress=progress)
            with f.begin() as db:
                summary = write_import(db, NamedActor("cli"), plan, progress=progress)
            bar.n = 100
            bar.refresh()
        except StudyImportError as exc:
            bar.close()
            if as_json:
                typer.echo(json.dumps({"imported": False, "source": exc.source,
                                       "problems": [p.to_json() for p in exc.problems]}))
            else:
                typer.echo(f"nothing imported: {len(exc.problems)} problem(s)", err=True)
                for p in exc.problems:
                    typer.echo("  " + p.text(exc.source), err=True)
            raise typer.Exit(1) from None
    out = summary.to_json()
    if as_json:
        typer.echo(json.dumps({"imported": not summary.unchanged, **out}))
    elif summary.unchanged:
        typer.echo(f"already imported (import {summary.previous_import}); nothing changed")
    else:
        typer.echo(f"imported {summary.subjects_created} new and {summary.subjects_reused} known "
                   f"subjects, {summary.sessions} sessions, {summary.conditions} conditions with "
                   f"recordings, {summary.ratings} ratings in {summary.seconds:g} s")


@import_app.command("package")
def import_cmd(file: Path = typer.Argument(..., exists=True, dir_okay=False,
                                           help="a data package zip from gaitloop export"),
               database: str | None = _DB, as_json: bool = _JSON) -> None:
    """Import an exported gaitloop data package into an empty database."""
    from gaitloop.study.package_import import ImportError_, import_package

    with _factory(database) as f:
        try:
            with f.begin() as db:
                counts = import_package(db, file, actor="cli")
        except (ImportError_, ValueError) as exc:
            typer.echo(f"import failed: {exc}", err=True)
            raise typer.Exit(1) from None
    typer.echo(json.dumps(counts) if as_json else
               "imported " + ", ".join(f"{n} {k}" for k, n in counts.items()))


def register(app: typer.Typer) -> None:
    app.add_typer(study_app, name="study")
    app.command("export")(export_cmd)
    app.add_typer(import_app, name="import")
