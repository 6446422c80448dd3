"""``gaitloop users``: accounts (an admin's work in the shell)."""

from __future__ import annotations

import json
import sys

import typer

app = typer.Typer(help="User accounts.", no_args_is_help=True)


def _session():  # type: ignore[no-untyped-def]
    from gaitloop.config import get_settings
    from gaitloop.db import make_engine, make_session_factory

    engine = make_engine(get_settings().database_url)
    return engine, make_session_factory(engine)


def _password_from_stdin(password_stdin: bool) -> str:
    """The password's first line from stdin; never a command-line argument (shell history)."""
    if not password_stdin:
        raise typer.BadParameter("pass --password-stdin and pipe the password in")
    return sys.stdin.readline().rstrip("\r\n")


@app.command()
def create(
    username: str = typer.Option(..., help="Login name (lower case)."),
    role: str = typer.Option(..., help="therapist, clinician, researcher or admin."),
    display_name: str = typer.Option("", help="Name shown in the UI (no patient data)."),
    password_stdin: bool = typer.Option(
        False, "--password-stdin", help="Read the password from standard input."
    ),
) -> None:
    """Create a user. The password is read from stdin (never from the command line)."""
    from gaitloop.accounts.users import AccountError, create_user

    password = _password_from_stdin(password_stdin)
    engine, factory = _session()
    try:
        with factory.begin() as session:
            info = create_user(
                session, username=username, role=role, password=password,
                display_name=display_name, actor="cli",
            )
    except AccountError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc
    finally:
        engine.dispose()
    typer.echo(f"created {info.username} ({info.role})")


@app.command("list")
def list_(as_json: bool = typer.Option(False, "--json", help="Machine-readable output.")) -> None:
    """List users and their roles."""
    from gaitloop.accounts.users import list_users

    engine, factory = _session()
    try:
        with factory() as session:
            users = list_users(session)
    finally:
        engine.dispose()
    if as_json:
        typer.echo(json.dumps([u.__dict__ for u in users], indent=2))
        return
    for u in users:
        state = "" if u.active else "  (inactive)"
        typer.echo(f"{u.username:<24} {u.role:<11} {u.display_name}{state}")


@app.command("set-password")
def set_password(
    username: str = typer.Argument(..., help="The account's login name."),
    password_stdin: bool = typer.Option(
        False, "--password-stdin", help="Read the new password from standard input."
    ),
    as_json: bool = typer.Option(False, "--json", help="Machine-readable output."),
) -> None:
    """Reset a user's password (the way back into an account); it signs the user out everywhere.

    The password is read from stdin, never from the command line. Audited as ``user.update``."""
    from sqlalchemy import select

    from gaitloop.accounts.user_admin import update_user
    from gaitloop.accounts.users import AccountError
    from gaitloop.db.models import User
    from gaitloop.runtime.audit import NamedActor

    password = _password_from_stdin(password_stdin)
    engine, factory = _session()
    try:
        with factory.begin() as session:
            user = session.scalar(select(User).where(User.username == username.strip().lower()))
            if user is None:
                typer.echo(f"error: no account named {username!r}", err=True)
                raise typer.Exit(2)
            update_user(session, user, NamedActor("cli"), password=password)
    except AccountError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc
    finally:
        engine.dispose()
    if as_json:
        typer.echo(json.dumps({"username": user.username, "password": "reset"}))
    else:
        typer.echo(f"password of {user.username} reset; their sessions are signed out")
