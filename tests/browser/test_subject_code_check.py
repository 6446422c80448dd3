"""The browser checks a subject code with the server's own rule (issue 21, item 9): the pattern
comes from /meta, compiles under the ``v`` flag current Chromium uses for ``<input pattern>``, and
accepts and refuses what the server does."""

from __future__ import annotations

import pytest
from playwright.sync_api import expect

from tests.browser.conftest import sign_in

pytestmark = pytest.mark.browser


def test_the_code_field_uses_the_servers_rule(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "clinician")
    form = page.get_by_role("form", name="Start a live trial")
    form.get_by_role("button", name="New subject…").click()
    code = page.get_by_role("form", name="New subject").get_by_label("Code")
    pattern = code.get_attribute("pattern")
    assert page.evaluate("(p) => { try { new RegExp(p, 'v'); return true; } catch { return false; } }",
                         pattern)
    for value, valid in (("s-07", True), ("LKM-2024-003", True), ("S 07", False), ("S_07", False),
                         ("-S07", False), ("S", False)):
        code.fill(value)
        assert code.evaluate("(el) => !el.validity.patternMismatch") is valid, value
    code.fill("S_07")
    expect(code).to_have_attribute("title", page.evaluate(
        "fetch('/api/v1/meta').then((r) => r.json()).then((m) => m.subject_code.rule)"))
