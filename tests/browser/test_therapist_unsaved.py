"""Half-entered ratings do not vanish without a word (issue 21, item 8): leaving a set whose pads
hold unsaved ratings asks first; Cancel keeps them, the confirmation goes to the other set."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect

from tests.browser.conftest import new_table8_session, sign_in

pytestmark = pytest.mark.browser


def test_leaving_a_set_with_unsaved_ratings_asks_first(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "therapist")
    new_table8_session(page)
    page.get_by_role("button", name=re.compile(r"^Start set")).click()
    page.get_by_role("button", name="Skip transient").click()
    for key in "2w":  # two of the four phases, not saved
        page.keyboard.press(key)
    entered = page.locator('.pad[aria-checked="true"]')
    expect(entered).to_have_count(2)
    set2 = page.get_by_role("button", name=re.compile(r"^Set 2:"))
    set2.click()
    question = page.get_by_role("group", name=re.compile(r"Your ratings of set 1 are not saved"))
    expect(question).to_be_visible()
    question.get_by_role("button", name="Cancel").click()
    expect(page.get_by_role("heading", name=re.compile(r"^Set 1 of 32"))).to_be_visible()
    expect(entered).to_have_count(2)  # still there
    set2.click()
    page.get_by_role("button", name="Go to set 2 without saving").click()
    expect(page.get_by_role("heading", name=re.compile(r"^Set 2 of 32"))).to_be_visible()
    # a set with nothing entered is left without a question
    page.get_by_role("button", name=re.compile(r"^Set 3:")).click()
    expect(page.get_by_role("heading", name=re.compile(r"^Set 3 of 32"))).to_be_visible()
