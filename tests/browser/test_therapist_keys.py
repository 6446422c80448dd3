"""Therapist, mouse and keyboard mixed (docs/guide-therapist.md, "Keyboard"): after clicking
*Start set* / *Skip transient* or a pad with the mouse, `Enter` still saves the set (it used to
press the focused timer button again — "Restart set" — and throw the rating window away)."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect

from tests.browser.conftest import new_table8_session, sign_in

pytestmark = pytest.mark.browser


def test_enter_saves_after_the_timer_and_pads_were_clicked(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "therapist")
    new_table8_session(page)

    # set 1: the timer by mouse, the pads by keys, then Enter
    page.get_by_role("button", name=re.compile(r"^Start set")).click()
    page.get_by_role("button", name="Skip transient").click()
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Rating window")
    for key in "2wdz":
        page.keyboard.press(key)
    page.keyboard.press("Enter")
    expect(page.get_by_test_id("save-note")).to_contain_text("Saved set 1: HS 2 · MS 2 · TO 3 · MSW 1")
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Rating window")  # not restarted
    page.keyboard.press("n")
    expect(page.get_by_role("heading", name=re.compile(r"^Set 2 of 32"))).to_be_visible()

    # set 2: everything by mouse except Enter (the focus is on the last pad clicked)
    page.get_by_role("button", name=re.compile(r"^Start set")).click()
    page.get_by_role("button", name="Skip transient").click()
    for name in (r"^Heel strike \(HS\): 3", r"^Mid-stance \(MS\): 3", r"^Toe off \(TO\): 2",
                 r"^Mid-swing \(MSW\): 2"):
        page.get_by_role("radio", name=re.compile(name)).click()
    page.keyboard.press("Enter")
    expect(page.get_by_test_id("save-note")).to_contain_text("Saved set 2: HS 3 · MS 3 · TO 2 · MSW 2")


def test_keyboard_activation_of_the_timer_keeps_its_focus(app_server, page) -> None:  # type: ignore[no-untyped-def]
    """Only a pointer click hands the keys back to the page; Tab + Space stays on the button."""
    sign_in(page, app_server, "therapist")
    new_table8_session(page)
    start = page.get_by_role("button", name=re.compile(r"^Start set"))
    start.focus()
    page.keyboard.press("Space")
    expect(page.get_by_test_id("timer-phase")).to_contain_text("Transient")
    assert page.evaluate("document.activeElement.textContent") == "Skip transient"
