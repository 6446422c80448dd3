"""A robot-adapter trial whose adapter sends nothing says so (issue 21, item 9): after
``/meta``'s ``no_samples_s`` without a sample the card shows "No samples arriving" instead of
"Measuring…" forever."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect

from tests.browser.conftest import sign_in

pytestmark = pytest.mark.browser


def test_an_adapter_that_sends_nothing_is_reported(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "clinician")
    form = page.get_by_role("form", name="Start a live trial")
    form.get_by_label("Subject").select_option(index=0)
    form.get_by_label("Device", exact=True).select_option("external")
    form.get_by_role("button", name="Start trial").click()
    page.wait_for_url(re.compile(r"#/trial/\d+$"))
    expect(page.get_by_test_id("measuring")).to_be_visible()
    silent = page.get_by_test_id("no-samples")
    expect(silent).to_be_visible(timeout=45_000)
    expect(silent).to_contain_text("No samples arriving")
    expect(silent).to_contain_text("robot adapter")
