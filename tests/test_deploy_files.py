"""Deployment files: docker-compose.yml is valid (Debian's docker-compose validates without an
engine) and safe by default; .dockerignore keeps the build context to what the image runs;
.env.example and docs/install.md describe them (issue 22 item 14)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from gaitloop.config import AppSettings

ROOT = Path(__file__).resolve().parents[1]
COMPOSE_FILE = ROOT / "docker-compose.yml"
SECRETS = {"POSTGRES_PASSWORD": "test-db-password",
           "GAITLOOP_SECRET_KEY": "test-secret-key-test-secret-key-0123456789"}


def _compose() -> str:
    exe = shutil.which("docker-compose")
    if exe is None:
        message = "docker-compose not installed (apt-get install docker-compose)"
        if os.environ.get("CI") or os.environ.get("GAITLOOP_REQUIRE_COMPOSE") == "1":
            pytest.fail(message)
        pytest.skip(message)
    return exe


def _run_config(tmp_path: Path, **env: str) -> subprocess.CompletedProcess[str]:
    """``docker-compose config`` with exactly ``env`` of the variables the file reads (none
    inherited from this shell, no .env file)."""
    names = set(re.findall(r"\$\{(\w+)", COMPOSE_FILE.read_text()))
    base = {k: v for k, v in os.environ.items() if k not in names}
    empty = tmp_path / "empty.env"
    empty.write_text("")
    return subprocess.run(
        [_compose(), "-f", str(COMPOSE_FILE), "--env-file", str(empty), "config"],
        env={**base, **env}, capture_output=True, text=True, check=False, cwd=tmp_path,
    )


def _config(tmp_path: Path, **env: str) -> dict:
    out = _run_config(tmp_path, **{**SECRETS, **env})
    assert out.returncode == 0, out.stderr
    return yaml.safe_load(out.stdout)


def test_compose_file_validates_and_wires_postgres(tmp_path: Path) -> None:
    config = _config(tmp_path)
    db, app = config["services"]["db"], config["services"]["app"]
    assert db["image"].startswith("postgres:16")
    assert "healthcheck" in db and "pgdata" in config["volumes"]
    assert any(str(v).startswith("pgdata:") or (isinstance(v, dict) and v.get("source") == "pgdata")
               for v in db["volumes"])
    assert app["depends_on"]["db"]["condition"] == "service_healthy"
    assert app["environment"]["GAITLOOP_DATABASE_URL"].startswith("postgresql+psycopg://")
    assert db["environment"]["POSTGRES_PASSWORD"] == SECRETS["POSTGRES_PASSWORD"]
    assert f":{SECRETS['POSTGRES_PASSWORD']}@db:" in app["environment"]["GAITLOOP_DATABASE_URL"]
    worker = config["services"]["worker"]
    assert worker["command"][:2] == ["gaitloop", "worker"]
    for name in ("migrate", "worker"):
        env = config["services"][name]["environment"]
        assert env["GAITLOOP_JOB_QUEUE"] == app["environment"]["GAITLOOP_JOB_QUEUE"]
        assert env["GAITLOOP_DATABASE_URL"] == app["environment"]["GAITLOOP_DATABASE_URL"]
        assert env["GAITLOOP_SECRET_KEY"] == app["environment"]["GAITLOOP_SECRET_KEY"]


def test_compose_refuses_to_start_without_a_secret_key(tmp_path: Path) -> None:
    out = _run_config(tmp_path, POSTGRES_PASSWORD="pw")
    assert out.returncode != 0 and "GAITLOOP_SECRET_KEY" in out.stderr


@pytest.mark.parametrize("value", [None, ""])
def test_compose_has_no_default_database_password(tmp_path: Path, value: str | None) -> None:
    env = {"GAITLOOP_SECRET_KEY": SECRETS["GAITLOOP_SECRET_KEY"]}
    if value is not None:
        env["POSTGRES_PASSWORD"] = value  # as a copied, unfilled .env.example gives it
    out = _run_config(tmp_path, **env)
    assert out.returncode != 0 and "POSTGRES_PASSWORD" in out.stderr
    text = COMPOSE_FILE.read_text()
    assert "POSTGRES_PASSWORD:-" not in text and "gaitloop:gaitloop@" not in text


def test_every_service_has_a_restart_policy(tmp_path: Path) -> None:
    services = _config(tmp_path)["services"]
    assert set(services) == {"db", "migrate", "app", "worker"}
    for name in ("db", "app", "worker"):
        assert services[name]["restart"] in {"unless-stopped", "always"}, name
    # The migration is a one-shot step: "no", so that a failed migration stops `up`.
    assert services["migrate"]["restart"] == "no"


def test_app_and_worker_wait_for_the_migrations_and_have_healthchecks(tmp_path: Path) -> None:
    services = _config(tmp_path)["services"]
    migrate = services["migrate"]
    assert migrate["command"] == ["gaitloop", "db", "upgrade"]
    assert migrate["depends_on"]["db"]["condition"] == "service_healthy"
    for name in ("app", "worker"):
        service = services[name]
        assert service["depends_on"]["migrate"]["condition"] == "service_completed_successfully"
        assert service["depends_on"]["db"]["condition"] == "service_healthy"
        assert "db upgrade" not in " ".join(service["command"])  # one migrator, not racing ones
        check = service["healthcheck"]
        assert check["test"][0] == "CMD" and check["retries"] >= 1 and "interval" in check
    assert "http://127.0.0.1:8000/api/v1/health" in " ".join(services["app"]["healthcheck"]["test"])
    worker_check = " ".join(services["worker"]["healthcheck"]["test"])
    assert "procrastinate_workers" in worker_check and "last_heartbeat" in worker_check
    # Every build uses this directory's Dockerfile (so .dockerignore applies).
    for name in ("migrate", "app", "worker"):
        assert Path(services[name]["build"]["context"]).resolve() == ROOT


def _published(service: dict) -> list[tuple[str, str]]:
    out = []
    for port in service.get("ports", []):
        if isinstance(port, dict):
            out.append((port.get("host_ip", ""), str(port["published"])))
        else:
            parts = str(port).split(":")
            assert len(parts) == 3, f"{port}: no host address (would publish on all interfaces)"
            out.append((parts[0], parts[1]))
    return out


def test_ports_are_published_on_localhost_unless_overridden(tmp_path: Path) -> None:
    services = _config(tmp_path)["services"]
    assert _published(services["app"]) == [("127.0.0.1", "8000"), ("127.0.0.1", "8081")]
    for name in ("db", "migrate", "worker"):
        assert not services[name].get("ports"), name
    moved = _config(tmp_path, PUBLISH_ADDRESS="10.1.2.3")["services"]["app"]
    assert _published(moved) == [("10.1.2.3", "8000"), ("10.1.2.3", "8081")]


def test_cookies_are_secure_by_default(tmp_path: Path) -> None:
    app = _config(tmp_path)["services"]["app"]
    secure = str(app["environment"]["GAITLOOP_COOKIE_SECURE"])
    assert AppSettings(cookie_secure=secure).cookie_secure is True  # type: ignore[arg-type]
    app = _config(tmp_path, GAITLOOP_COOKIE_SECURE="false")["services"]["app"]
    assert AppSettings(cookie_secure=app["environment"]["GAITLOOP_COOKIE_SECURE"]).cookie_secure is False


def test_trusted_proxies_default_to_none(tmp_path: Path) -> None:
    env = _config(tmp_path)["services"]["app"]["environment"]
    assert AppSettings(trusted_proxies=env["GAITLOOP_TRUSTED_PROXIES"]).trusted_proxies == []
    assert env["FORWARDED_ALLOW_IPS"] == ""  # uvicorn's own list: nobody either
    env = _config(tmp_path, GAITLOOP_TRUSTED_PROXIES="172.18.0.1")["services"]["app"]["environment"]
    assert env["GAITLOOP_TRUSTED_PROXIES"] == env["FORWARDED_ALLOW_IPS"] == "172.18.0.1"


def test_image_tells_uvicorn_to_trust_no_proxy() -> None:
    env = re.search(r'FORWARDED_ALLOW_IPS=("[^"]*"|\S*)', (ROOT / "Dockerfile").read_text())
    assert env is not None and env.group(1) in {'""', "''"}


def _env_example() -> dict[str, str]:
    values = {}
    for line in (ROOT / ".env.example").read_text().splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            name, _, value = line.partition("=")
            values[name.strip()] = value.strip()
    return values


def test_env_example_names_every_variable_and_holds_no_secret() -> None:
    example = _env_example()
    assert set(re.findall(r"\$\{(\w+)", COMPOSE_FILE.read_text())) == set(example)
    assert example["POSTGRES_PASSWORD"] == "" and example["GAITLOOP_SECRET_KEY"] == ""
    assert example["PUBLISH_ADDRESS"] == "127.0.0.1"
    assert example["GAITLOOP_COOKIE_SECURE"] == "true"
    assert example["GAITLOOP_TRUSTED_PROXIES"] == ""


def test_compose_accepts_the_filled_in_env_example(tmp_path: Path) -> None:
    env = {**_env_example(), **SECRETS}
    config = _config(tmp_path, **env)
    assert _published(config["services"]["app"])[0] == ("127.0.0.1", "8000")


# --- .dockerignore -------------------------------------------------------------------------------

def _pattern_regex(pattern: str) -> re.Pattern[str]:
    """A .dockerignore pattern as a regex, with Docker's rules: Go's filepath.Match (``*`` and
    ``?`` stop at ``/``, ``[...]`` classes) plus ``**`` for any number of directories."""
    out, i = "", 0
    while i < len(pattern):
        c = pattern[i]
        if pattern.startswith("**/", i):
            out, i = out + "(?:.*/)?", i + 3
        elif pattern.startswith("**", i):
            out, i = out + ".*", i + 2
        elif c == "*":
            out, i = out + "[^/]*", i + 1
        elif c == "?":
            out, i = out + "[^/]", i + 1
        elif c == "[":
            end = pattern.index("]", i)
            out, i = out + "[" + pattern[i + 1:end].replace("!", "^", 1) + "]", end + 1
        else:
            out, i = out + re.escape(c), i + 1
    return re.compile(out + r"\Z")


def _dockerignore() -> list[tuple[bool, re.Pattern[str]]]:
    rules = []
    for line in (ROOT / ".dockerignore").read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        negate = line.startswith("!")
        pattern = line.lstrip("!").strip().strip("/")
        rules.append((negate, _pattern_regex(os.path.normpath(pattern))))
    return rules


def _in_context(path: str, rules: list[tuple[bool, re.Pattern[str]]]) -> bool:
    """Whether ``path`` reaches the build context: the last rule that matches the path or one
    of its parent directories decides (as Docker's patternmatcher does)."""
    parts = path.split("/")
    prefixes = ["/".join(parts[:n]) for n in range(1, len(parts) + 1)]
    included = True
    for negate, regex in rules:
        if any(regex.match(p) for p in prefixes):
            included = negate
    return included


def test_dockerignore_matcher_follows_docker_rules() -> None:
    rules = [(False, _pattern_regex("*")), (True, _pattern_regex("src")),
             (False, _pattern_regex("**/__pycache__"))]
    assert not _in_context("x.txt", rules) and not _in_context("lib/a.py", rules)
    assert _in_context("src/a.py", rules) and _in_context("src/deep/b.py", rules)
    assert not _in_context("src/__pycache__/a.pyc", rules)
    assert _pattern_regex("*.py[cod]").match("a.pyc") and not _pattern_regex("*.py[cod]").match("a.py")


LEFT_OUT = [
    ".venv/bin/python", ".venv/lib/python3.11/site-packages/numpy/__init__.py", ".tools/uv",
    ".git/HEAD", ".git/objects/ab/cdef", "var/gaitloop.db", "var/secret_key", "var/recordings/1.npz",
    "node_modules/x/index.js", "frontend/node_modules/x/index.js", ".env", "frontend/.env",
    ".pytest_cache/v/cache", ".ruff_cache/0.5/x", "backend/gaitloop/__pycache__/config.cpython-311.pyc",
    "backend/gaitloop/config.pyc", "backend/gaitloop.egg-info/PKG-INFO", "docs/images/ui.png",
    "tests/test_deploy_files.py", "bench/results/x.json", ".coverage", "build/lib/x.py", "dist/x.whl",
    ".ci/run", "Makefile", "docker-compose.yml", ".env.example",
]

NEEDED = [  # what the image runs (Dockerfile's COPYs, app.FRONTEND_DIR, db.migrate, hatch's readme)
    "pyproject.toml", "uv.lock", "README.md", "alembic.ini", "backend/gaitloop/__init__.py",
    "backend/gaitloop/api/app.py", "frontend/index.html", "frontend/js/app.js",
    "migrations/env.py", "migrations/script.py.mako",
]


@pytest.mark.parametrize("path", LEFT_OUT)
def test_dockerignore_leaves_out(path: str) -> None:
    assert not _in_context(path, _dockerignore())


def test_dockerignore_keeps_what_the_image_runs() -> None:
    rules = _dockerignore()
    assert [p for p in NEEDED if not _in_context(p, rules)] == []
    tracked = subprocess.run(["git", "ls-files", "backend", "frontend", "migrations"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout.split()
    assert len(tracked) > 50
    assert [p for p in tracked if not _in_context(p, rules)] == []
    # Every source the Dockerfile copies by name is in the context.
    for line in (ROOT / "Dockerfile").read_text().splitlines():
        words = line.split()
        if words[:1] == ["COPY"] and not any(w.startswith("--from") for w in words):
            for source in words[1:-1]:
                if source != ".":
                    assert _in_context(source, rules), source


# --- docs ----------------------------------------------------------------------------------------

def test_install_docs_cover_deploying() -> None:
    text = (ROOT / "docs" / "install.md").read_text()
    assert "\n## Deploying" in text
    section = text.split("\n## Deploying", 1)[1].split("\n## ", 1)[0]
    for needle in (".env.example", "POSTGRES_PASSWORD", "GAITLOOP_SECRET_KEY", "PUBLISH_ADDRESS",
                   "127.0.0.1", "GAITLOOP_COOKIE_SECURE", "GAITLOOP_TRUSTED_PROXIES",
                   "X-Forwarded-For", "HTTPS", "restart", "healthcheck", "migrate",
                   ".dockerignore", "pip-audit", "network"):
        assert needle in section, needle
