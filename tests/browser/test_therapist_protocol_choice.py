"""Therapist: the new-session form offers Table VIII (default) or the optional multi_deviation
protocol; a multi_deviation session has 32 sets that move 2–4 settings each."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect

from tests.browser.conftest import query, sign_in

pytestmark = pytest.mark.browser


def test_therapist_starts_a_multi_deviation_session(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "therapist")
    page.locator(".subject-btn").first.click()
    choice = page.get_by_label("Protocol")
    expect(choice).to_have_value("table8")
    expect(page.get_by_role("button", name="Start Table VIII session")).to_be_visible()
    choice.select_option("multi_deviation")
    expect(page.get_by_test_id("protocol-note")).to_contain_text("2–4 random settings")
    page.get_by_role("button", name="Start multi_deviation session").click()
    page.wait_for_url(re.compile(r"#/collect/session/\d+$"))
    session_id = int(page.url.rsplit("/", 1)[1])
    expect(page.get_by_text(re.compile(r"· multi_deviation$"))).to_be_visible()
    sets = page.get_by_role("list", name="Protocol sets").locator("li")
    expect(sets).to_have_count(32)
    expect(page.get_by_role("heading", name=re.compile(r"^Set 1 of 32"))).to_be_visible()
    rows = query(app_server, "SELECT protocol FROM sessions WHERE id = :s", s=session_id)
    assert [tuple(r) for r in rows] == [("multi_deviation",)]
    # the set list names each deviation: sets 2–32 move 2–4 settings (comma-separated)
    texts = sets.all_inner_texts()
    assert "IPG" in texts[0]
    assert all(1 <= t.count(",") <= 3 for t in texts[1:]), texts
