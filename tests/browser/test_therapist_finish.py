"""Therapist, ending a data-collection session from the session view (docs/guide-therapist.md):
*Finish session…* says how many sets the therapist has not rated before anything is final, *Keep
rating* changes nothing, finishing stores the status and end time, leads back to the subject's
sessions and closes the session for ratings; with sets unrated the session can be aborted instead.
Before, the only way to end one was the API (PATCH /sessions/{id})."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect

from tests.browser.conftest import eventually, new_table8_session, query, sign_in

pytestmark = pytest.mark.browser


def _status(app_server, session_id: int):  # type: ignore[no-untyped-def]
    return query(app_server, "SELECT status, ended_at FROM sessions WHERE id = :s", s=session_id)[0]


def test_finish_after_a_warning_about_unrated_sets(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "therapist")
    session_id = new_table8_session(page)
    page.get_by_role("button", name=re.compile(r"^Start set")).click()
    page.get_by_role("button", name="Skip transient").click()
    for key in "2wdz":
        page.keyboard.press(key)
    page.keyboard.press("Enter")
    expect(page.get_by_test_id("save-note")).to_contain_text("Saved set 1")

    ask = page.get_by_role("button", name="Finish session…")
    ask.click()
    expect(ask).to_have_attribute("aria-expanded", "true")
    summary = page.get_by_test_id("finish-summary")
    expect(summary).to_contain_text("You have not rated 31 of the 32 sets")
    # the safe choice is the primary one and has the focus; finishing is final
    keep = page.get_by_test_id("keep-rating")
    expect(keep).to_be_focused()
    assert "primary" in (keep.get_attribute("class") or "")
    assert "primary" not in (page.get_by_role("button", name="Finish with 31 sets unrated")
                             .get_attribute("class") or "")
    keep.click()
    expect(summary).to_be_hidden()
    assert _status(app_server, session_id)[0] == "open"  # nothing final yet

    ask.click()
    page.get_by_role("button", name="Finish with 31 sets unrated").click()
    page.wait_for_url(re.compile(r"#/collect/subject/\d+$"))
    expect(page.get_by_text(f"Session {session_id} finished")).to_be_visible()
    status, ended = eventually(lambda: _status(app_server, session_id), lambda r: r[0] == "finished")
    assert status == "finished" and ended is not None
    expect(page.get_by_role("link", name=f"Review session {session_id}")).to_be_visible()

    page.get_by_role("link", name=f"Review session {session_id}").click()
    expect(page.get_by_text("This session is finished; ratings are closed.")).to_be_visible()
    expect(page.get_by_role("button", name="Finish session…")).to_have_count(0)
    expect(page.get_by_role("radio").first).to_be_disabled()


def test_abort_is_offered_only_while_sets_are_unrated(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "therapist")
    session_id = new_table8_session(page)
    page.get_by_role("button", name="Finish session…").click()
    expect(page.get_by_test_id("finish-summary")).to_contain_text("You have not rated 32 of the 32 sets")
    page.get_by_role("button", name="Abort session").click()
    page.wait_for_url(re.compile(r"#/collect/subject/\d+$"))
    status, ended = eventually(lambda: _status(app_server, session_id), lambda r: r[0] == "aborted")
    assert status == "aborted" and ended is not None
