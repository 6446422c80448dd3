"""Playwright driving Debian's Chromium (Playwright's own browser download cannot work here).

Screenshots for the user guides go to a temporary folder of the run unless
``GAITLOOP_SCREENSHOTS`` names a folder (``make screenshots`` points it at docs/images).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

CHROMIUM = os.environ.get("GAITLOOP_CHROMIUM", "/usr/bin/chromium")
SHOTS_ENV = "GAITLOOP_SCREENSHOTS"
_images: list[Path] = []
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.fixture(scope="session", autouse=True)
def _screenshot_folder(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    chosen = os.environ.get(SHOTS_ENV)
    _images.append(Path(chosen).resolve() if chosen else tmp_path_factory.mktemp("screenshots"))
    yield
    _images.clear()


def images_dir() -> Path:
    """Where screenshots for the guides go: ``GAITLOOP_SCREENSHOTS``, else the run's tmp dir."""
    folder = _images[-1]
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@pytest.fixture(scope="session")
def browser() -> Iterator[object]:
    if not (Path(CHROMIUM).exists() or shutil.which(CHROMIUM)):
        message = f"Chromium not found at {CHROMIUM} (apt-get install chromium)"
        if os.environ.get("GAITLOOP_REQUIRE_BROWSER") == "1":
            pytest.fail(message + "; GAITLOOP_REQUIRE_BROWSER=1 makes this a failure")
        pytest.skip(message)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture
def page(browser):  # type: ignore[no-untyped-def]
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    pg = context.new_page()
    try:
        yield pg
    finally:
        context.close()


def screenshot(page, name: str) -> Path:  # type: ignore[no-untyped-def]
    """Save a screenshot for the user guides (into :func:`images_dir`)."""
    path = images_dir() / f"{name}.png"
    # passing notifications would cover the view in the guides' pictures
    page.evaluate("document.querySelectorAll('#toasts > *').forEach((e) => e.remove())")
    page.screenshot(path=str(path), full_page=True)
    return path


# --- one seeded server for the whole browser suite ---------------------------------------------

API = "/api/v1"

# The start of a page.evaluate body that mounts a recommendation card on its own, with no-op
# handlers: ``meta`` and ``card`` are in scope after it.
MOUNT_REC_CARD = """
  const { loadMeta } = await import('/js/meta.js');
  const { recCard } = await import('/js/components/rec-card.js');
  const meta = await loadMeta();
  const noop = () => {};
  const card = recCard(meta, { onAnswer: noop, onApply: noop, onApplyOther: noop, onPhysiological: noop });
  document.body.append(card.el);"""


@pytest.fixture(scope="session")
def app_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[object]:
    """A real server with the demo users, two simulated subjects and an active model.

    Shared by every browser module (starting and seeding one costs most of the suite's time);
    tests use their own subjects, sessions and trials, so they do not depend on each other.
    """
    from tests.conftest import LiveServer

    reuse = os.environ.get("GAITLOOP_BROWSER_SERVER")  # "url database_url" of a running server
    if reuse:  # for working on the UI only: a seeded server you started yourself
        from types import SimpleNamespace

        url, database_url = reuse.split()
        yield SimpleNamespace(url=url, database_url=database_url)
        return
    server = LiveServer(tmp_path_factory.mktemp("browser"), seed_subjects=2)
    try:
        yield server
    finally:
        server.stop()


def after_key(page, key: str, selector: str) -> dict:  # type: ignore[no-untyped-def]
    """Press ``key`` and return what the page showed once its own key handlers had run: the
    event's ``key`` and ``prevented`` (``defaultPrevented``), and the ``text`` of ``selector``.

    Read by a keydown listener on ``window``, which the event reaches after every listener on
    the document and its elements; this waits for that listener to have run (a barrier), not for
    a length of time, so "the key did nothing" is checked once the key was handled.
    """
    page.evaluate("""(selector) => {
      window.__afterKey = null;
      window.addEventListener("keydown", (e) => {
        window.__afterKey = { key: e.key, prevented: e.defaultPrevented,
                              text: document.querySelector(selector)?.textContent ?? null };
      }, { once: true });
    }""", selector)
    page.keyboard.press(key)
    page.wait_for_function("() => window.__afterKey !== null", timeout=10_000)
    return page.evaluate("() => window.__afterKey")


def rate_with_keys(page, keys: str) -> None:  # type: ignore[no-untyped-def]
    """Rate the live trial's current step with the keyboard pads (e.g. "2wdx") and save."""
    page.locator("body").click(position={"x": 5, "y": 300})
    for key in keys:
        page.keyboard.press(key)
    page.get_by_role("button", name="Save ratings").click()


def sign_in(page, server, role: str) -> None:  # type: ignore[no-untyped-def]
    """Sign in through the form as the demo user of ``role`` and wait for the header."""
    from tests.conftest import DEMO_PASSWORD

    page.goto(server.url + "/")
    page.get_by_label("Username").fill(role)
    page.get_by_label("Password").fill(DEMO_PASSWORD)
    page.get_by_role("button", name="Sign in").click()
    page.get_by_test_id("who-role").wait_for(timeout=15_000)


def query(server, sql: str, **params):  # type: ignore[no-untyped-def]
    """Rows from the server's database (what the browser's clicks stored)."""
    import sqlalchemy as sa

    engine = sa.create_engine(server.database_url)
    try:
        with engine.connect() as conn:
            return conn.execute(sa.text(sql), params).all()
    finally:
        engine.dispose()


def eventually(read, check, timeout_s: float = 10.0):  # type: ignore[no-untyped-def]
    """``read()`` again until ``check(value)`` holds (a request's commit may land just after its
    response reached the page); returns the last value."""
    import time

    deadline = time.monotonic() + timeout_s
    value = read()
    while not check(value) and time.monotonic() < deadline:
        time.sleep(0.2)
        value = read()
    return value


def new_table8_session(page) -> int:  # type: ignore[no-untyped-def]
    """As the signed-in therapist: open the first subject, start a Table VIII session, wait for
    set 1; returns the session id."""
    import re

    from playwright.sync_api import expect

    page.locator(".subject-btn").first.click()
    page.get_by_role("button", name="Start Table VIII session").click()
    page.wait_for_url(re.compile(r"#/collect/session/\d+$"))
    expect(page.get_by_role("heading", name=re.compile(r"^Set 1 of 32"))).to_be_visible()
    return int(page.url.rsplit("/", 1)[1])
