"""The CLI: help lists the commands; db upgrade and users create/list work end to end.

The commands run in this process (typer's CliRunner, :func:`tests.conftest.run_cli`), which
raises what a real process would print as a traceback. Only the entry point itself,
``python -m gaitloop``, is started as a process of its own.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import run_cli


def _run(args: list[str], env: dict[str, str | None], stdin: str | None = None):  # type: ignore[no-untyped-def]
    return run_cli(args, env, input=stdin)


def test_help_lists_commands() -> None:
    """A real process: ``python -m gaitloop`` (the module entry point the image and make run use)
    starts and lists the commands."""
    out = subprocess.run([sys.executable, "-m", "gaitloop", "--help"], env=dict(os.environ),
                         capture_output=True, text=True, check=False)
    assert out.returncode == 0, out.stderr
    for cmd in ("serve", "db", "users", "demo"):
        assert cmd in out.stdout


def test_db_upgrade_and_users(tmp_path: Path) -> None:
    env = {"GAITLOOP_DATABASE_URL": f"sqlite:///{tmp_path / 'cli.db'}"}
    assert _run(["db", "upgrade"], env).exit_code == 0
    created = _run(
        ["users", "create", "--username", "t.one", "--role", "therapist", "--password-stdin"],
        env, stdin="long-enough-password\n",
    )
    assert created.exit_code == 0, created.stderr
    bad_role = _run(
        ["users", "create", "--username", "x.two", "--role", "surgeon", "--password-stdin"],
        env, stdin="long-enough-password\n",
    )
    assert bad_role.exit_code == 2 and "role must be one of" in bad_role.stderr
    short = _run(
        ["users", "create", "--username", "x.three", "--role", "admin", "--password-stdin"],
        env, stdin="short\n",
    )
    assert short.exit_code == 2 and "at least" in short.stderr
    listed = json.loads(_run(["users", "list", "--json"], env).stdout)
    assert [(u["username"], u["role"]) for u in listed] == [("t.one", "therapist")]
    # the way back into an account: a new password from stdin, checked like any password
    reset = _run(["users", "set-password", "t.one", "--password-stdin"], env,
                 stdin="another-long-passphrase\n")
    assert reset.exit_code == 0 and "reset" in reset.stdout, reset.stderr
    weak = _run(["users", "set-password", "t.one", "--password-stdin"], env, stdin="password12\n")
    assert weak.exit_code == 2
    nobody = _run(["users", "set-password", "x.none", "--password-stdin"], env, stdin="x\n")
    assert nobody.exit_code == 2 and "no account named" in nobody.stderr
    from sqlalchemy import select

    from gaitloop.accounts.users import verify_password
    from gaitloop.db import make_engine, make_session_factory
    from gaitloop.db.models import User

    engine = make_engine(env["GAITLOOP_DATABASE_URL"])
    with make_session_factory(engine)() as db:
        stored = db.scalar(select(User.password_hash).where(User.username == "t.one"))
    engine.dispose()
    assert verify_password(stored, "another-long-passphrase")
    assert not verify_password(stored, "long-enough-password")


def test_demo_setup_prints_passwords_once(tmp_path: Path) -> None:
    env: dict[str, str | None] = {
        "GAITLOOP_DATABASE_URL": f"sqlite:///{tmp_path / 'demo.db'}",
        "GAITLOOP_DEMO": "1",
        "GAITLOOP_DEMO_PASSWORD": None,  # unset: the passwords are generated and printed
    }
    assert _run(["db", "upgrade"], env).exit_code == 0
    first = _run(["demo", "setup", "--no-seed-study"], env)
    assert first.exit_code == 0, first.stderr
    for role in ("therapist", "clinician", "researcher", "admin"):
        assert f"user {role}" in first.stdout
    second = _run(["demo", "setup", "--no-seed-study"], env)
    assert "password" not in second.stdout.replace("passwords were printed", "")
    listed = json.loads(_run(["users", "list", "--json"], env).stdout)
    assert sorted(u["role"] for u in listed) == ["admin", "clinician", "researcher", "therapist"]


@pytest.mark.slow
def test_demo_seed_fills_an_empty_database_once(tmp_path: Path) -> None:
    """The demo seeder stores a simulated Table VIII study and activates a trained model."""
    import sqlalchemy as sa

    db = tmp_path / "seed.db"
    env = {"GAITLOOP_DATABASE_URL": f"sqlite:///{db}", "GAITLOOP_DEMO": "1"}
    assert _run(["db", "upgrade"], env).exit_code == 0
    out = _run(["demo", "seed", "--subjects", "1", "--seed", "7", "--json"], env)
    assert out.exit_code == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result == {"subjects": 1, "conditions": 32, "ratings": 32 * 2 * 4, "model_version": 1}
    engine = sa.create_engine(f"sqlite:///{db}")
    with engine.connect() as conn:
        active = conn.execute(sa.text("SELECT version FROM models WHERE active")).scalars().all()
        recordings = conn.execute(sa.text("SELECT count(*) FROM recordings")).scalar()
    engine.dispose()
    assert active == [1] and recordings == 32
    again = _run(["demo", "seed", "--subjects", "1"], env)
    assert again.exit_code == 2 and "seeds only an empty" in again.stderr


def test_study_commands_on_an_unmigrated_database_say_what_to_do(tmp_path: Path) -> None:
    env: dict[str, str | None] = {}
    missing = tmp_path / "typo.db"
    out = _run(["study", "table7", "--database", f"sqlite:///{missing}"], env)
    assert out.exit_code == 2 and "no database at" in out.stderr
    assert not missing.exists()  # nothing created behind a typo

    empty = tmp_path / "empty.db"
    empty.touch()
    pkg = tmp_path / "pkg.zip"
    pkg.write_bytes(b"not looked at")
    out = _run(["import", "package", str(pkg), "--database", f"sqlite:///{empty}"], env)
    assert out.exit_code == 2 and "has no schema" in out.stderr and "db upgrade" in out.stderr

    url = f"sqlite:///{empty}"
    assert _run(["db", "upgrade", "--database", url], env).exit_code == 0
    assert _run(["db", "current", "--database", url], env).stdout.strip() != "(empty)"
    out = _run(["study", "table7", "--database", url, "--json"], env)
    assert out.exit_code == 0, out.stderr


def test_study_agreement_without_answers_says_so(tmp_path: Path) -> None:
    """An empty study printed a bare "all"; it says that no answers are logged (``--json`` keeps
    the structure)."""
    url = f"sqlite:///{tmp_path / 'agree.db'}"
    env: dict[str, str | None] = {}
    assert _run(["db", "upgrade", "--database", url], env).exit_code == 0
    out = _run(["study", "agreement", "--database", url], env)
    assert out.exit_code == 0, out.stderr
    assert out.stdout.strip() == (
        "no answers logged yet (0 finished trials, 0 recommendations without an answer)")
    raw = json.loads(_run(["study", "agreement", "--database", url, "--json"], env).stdout)
    assert raw["n_trials"] == 0 and raw["all"]["by_therapist"] == {}
    assert set(raw["all"]["overall"]) >= {"agree", "disagree", "unsure", "no_response"}
