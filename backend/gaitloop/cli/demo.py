"""``gaitloop demo``: demo accounts and the simulated demo study used by ``make run``."""

from __future__ import annotations

import typer

app = typer.Typer(help="Demo accounts and data.", no_args_is_help=True)


DEFAULT_SUBJECTS = 6
DEFAULT_SEED = 2020


def _seed(subjects: int, seed: int, *, only_if_empty: bool, as_json: bool = False) -> None:
    import json

    from sqlalchemy import func, select
    from tqdm import tqdm

    from gaitloop.config import get_settings
    from gaitloop.db import make_engine, make_session_factory
    from gaitloop.db.models import Subject
    from gaitloop.demo.seed_study import seed_demo_study

    engine = make_engine(get_settings().database_url)
    try:
        factory = make_session_factory(engine)
        with factory() as session:
            has_data = bool(session.scalar(select(func.count(Subject.id))))
        if has_data:
            if only_if_empty:
                typer.echo("Demo study present already (the database has subjects).")
                return
            typer.echo("error: the database has subjects; the demo seeds only an empty one",
                       err=True)
            raise typer.Exit(2)
        bar = tqdm(total=100, desc="demo study", unit="%", disable=as_json, leave=False)

        def progress(fraction: float, message: str) -> None:
            bar.n = round(100 * fraction)
            bar.set_postfix_str(message[:40])
            bar.refresh()

        result = seed_demo_study(factory, subjects, seed, progress=progress)
        bar.close()
    finally:
        engine.dispose()
    if as_json:
        typer.echo(json.dumps(result))
    else:
        typer.echo(f"Demo study: {result['subjects']} subjects, {result['conditions']} conditions, "
                   f"{result['ratings']} ratings; model v{result['model_version']} active.")


def _setup() -> None:
    from gaitloop.config import get_settings
    from gaitloop.db import make_engine, make_session_factory
    from gaitloop.demo.seed_accounts import ensure_demo_accounts

    settings = get_settings()
    engine = make_engine(settings.database_url)
    try:
        factory = make_session_factory(engine)
        with factory.begin() as session:
            created = ensure_demo_accounts(session, settings)
    finally:
        engine.dispose()
    if created:
        typer.echo("Demo accounts (shown once; set GAITLOOP_DEMO_PASSWORD to choose):")
        for username, role, password in created:
            typer.echo(f"  {role:<11} user {username:<12} password {password}")
    else:
        typer.echo("Demo accounts exist already (their passwords were printed on first start).")


@app.command()
def setup(
    seed_study: bool = typer.Option(True, "--seed-study/--no-seed-study",
                                    help="Also seed the demo study if the database is empty."),
) -> None:
    """Create one demo account per role (passwords printed once) and seed the demo study."""
    _setup()
    if seed_study:
        _seed(DEFAULT_SUBJECTS, DEFAULT_SEED, only_if_empty=True)


@app.command()
def seed(
    subjects: int = typer.Option(DEFAULT_SUBJECTS, min=1, max=40, help="Virtual subjects."),
    seed: int = typer.Option(DEFAULT_SEED, help="Master seed (reproducible)."),
    as_json: bool = typer.Option(False, "--json", help="Machine-readable output."),
) -> None:
    """Fill an empty database with a simulated data-collection study (Table VIII, two virtual
    therapists) and train and activate a model from it."""
    _seed(subjects, seed, only_if_empty=False, as_json=as_json)


@app.command()
def start() -> None:
    """What ``make run`` calls: migrate, set up the demo, then serve — in one process."""
    from gaitloop.cli.serve import run_server
    from gaitloop.config import get_settings
    from gaitloop.db import migrate

    settings = get_settings()
    if not settings.demo:
        raise typer.BadParameter("demo start needs GAITLOOP_DEMO=1")
    migrate.upgrade(settings.database_url)
    typer.echo(f"database {settings.database_url} at revision "
               f"{migrate.current_revision(settings.database_url)}")
    _setup()
    _seed(DEFAULT_SUBJECTS, DEFAULT_SEED, only_if_empty=True)
    typer.echo(f"serving on http://{settings.host}:{settings.port}")
    run_server(settings)
