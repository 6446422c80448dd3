"""Therapist, what the set timer locks (docs/guide-therapist.md, section 3): during the transient
the pads *and* Save ratings are locked (Save stayed enabled, and Save or Enter stored ratings of
walking that was not steady yet), with the reason shown; on a finished session Start set is
switched off with a short explanation (it stayed enabled and ran a timer for nothing)."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect

from tests.browser.conftest import after_key, eventually, new_table8_session, query, sign_in

pytestmark = pytest.mark.browser


def test_save_is_locked_during_the_transient(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "therapist")
    session_id = new_table8_session(page)
    save = page.get_by_role("button", name="Save ratings")
    lock = page.get_by_test_id("save-lock")
    for key in "2wdz":  # rated before the set was started
        page.keyboard.press(key)
    expect(save).to_be_enabled()
    expect(lock).to_be_hidden()

    page.get_by_role("button", name=re.compile(r"^Start set")).click()
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Transient")
    expect(page.get_by_role("radio").first).to_be_disabled()
    expect(save).to_be_disabled()
    expect(lock).to_be_visible()
    expect(lock).to_contain_text("Saving opens with the rating window")
    assert "rating window" in (save.get_attribute("title") or "")
    # Enter does not save either: once the page's key handlers have run, saving has not begun
    # (a save says "Saving…" before it sends anything) and the key was not taken as a save
    seen = after_key(page, "Enter", '[data-testid="save-note"]')
    assert not seen["prevented"] and "Sav" not in seen["text"], seen
    expect(page.get_by_test_id("save-note")).not_to_contain_text("Sav")

    page.get_by_role("button", name="Skip transient").click()
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Rating window")
    expect(save).to_be_enabled()
    expect(lock).to_be_hidden()
    assert not save.get_attribute("title")
    page.keyboard.press("Enter")
    expect(page.get_by_test_id("save-note")).to_contain_text("Saved set 1: HS 2 · MS 2 · TO 3 · MSW 1")
    rows = eventually(lambda: query(app_server, "SELECT count(*) FROM ratings r JOIN conditions c "
                                    "ON c.id = r.condition_id WHERE c.session_id = :s", s=session_id),
                      lambda r: r[0][0] == 4)
    assert rows[0][0] == 4


def test_a_finished_session_has_no_set_timer(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "therapist")
    session_id = new_table8_session(page)
    csrf = page.evaluate("document.cookie.match(/(?:^|;\\s*)gaitloop_csrf=([^;]*)/)[1]")
    res = page.request.patch(f"{app_server.url}/api/v1/sessions/{session_id}",
                             data={"status": "finished"}, headers={"X-CSRF-Token": csrf})
    assert res.status == 200, res.text()
    page.reload()
    expect(page.get_by_role("heading", name=re.compile(r"^Set 1 of 32"))).to_be_visible()
    start = page.get_by_role("button", name=re.compile(r"^Start set"))
    expect(start).to_be_disabled()
    phase = page.get_by_test_id("timer-phase")
    expect(phase).to_have_text("This session is finished: there are no sets left to time.")
    assert "finished" in (start.get_attribute("title") or "")
    page.locator("body").click()
    # the key does not start it either (starting shows the transient at once)
    seen = after_key(page, "Space", '[data-testid="timer-phase"]')
    assert "Transient" not in seen["text"] and "finished" in seen["text"], seen
    expect(phase).not_to_contain_text("Transient")
    # another set: still off
    page.get_by_role("button", name=re.compile(r"^Set 2:")).click()
    expect(page.get_by_role("heading", name=re.compile(r"^Set 2 of 32"))).to_be_visible()
    expect(start).to_be_disabled()
    expect(phase).to_contain_text("This session is finished")
