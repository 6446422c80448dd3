"""The researcher's "with signal files" export runs as a job: the study view shows its progress
up to 100 %, then a download link whose file has the signal files and the checksum the server
announces; the recent-exports list offers it again after a reload; no accessibility violations."""

from __future__ import annotations

import hashlib
import io
import zipfile

import pytest
from playwright.sync_api import expect

from tests.browser.a11y import audit
from tests.browser.conftest import query, sign_in

pytestmark = pytest.mark.browser


def test_export_with_signals_runs_as_a_job_with_progress_and_a_download(app_server, page) -> None:  # type: ignore[no-untyped-def]
    # a demo subject (walked and recorded): other browser tests add subjects to the same server
    code = query(app_server, "SELECT code FROM subjects WHERE code LIKE 'D-%' ORDER BY code "
                 "LIMIT 1")[0][0]
    recorded = query(app_server, "SELECT count(*) FROM recordings r JOIN conditions c ON "
                     "c.id = r.condition_id JOIN sessions s ON s.id = c.session_id JOIN subjects "
                     "u ON u.id = s.subject_id WHERE u.code = :c AND r.n_samples > 0", c=code)[0][0]
    sign_in(page, app_server, "researcher")
    page.get_by_role("link", name="Study").click()
    page.get_by_label("Subjects").fill(code)
    page.get_by_role("button", name="Apply filter").click()
    page.get_by_test_id("download-zip-signals").click()
    bar = page.get_by_test_id("job-progress")
    expect(bar).to_have_attribute("aria-valuenow", "100", timeout=120_000)
    link = page.get_by_test_id("download-export")
    expect(link).to_be_visible()
    expect(page.get_by_test_id("export-ready")).to_contain_text(f"{recorded} signal files")
    expect(page.get_by_test_id("export-error")).to_have_text("")
    audit(page, "researcher: study, export with signal files done")

    href = link.get_attribute("href")
    res = page.request.get(app_server.url + href)
    assert res.status == 200 and res.headers["content-type"] == "application/zip"
    assert hashlib.sha256(res.body()).hexdigest() == res.headers["x-content-sha256"]
    names = zipfile.ZipFile(io.BytesIO(res.body())).namelist()
    assert sum(n.startswith("signals/") for n in names) == recorded > 0
    assert "datapackage.json" in names

    page.reload()
    page.get_by_test_id("who-role").wait_for()
    listed = page.get_by_test_id("export-list")
    expect(listed).to_contain_text("Recent exports with signal files")
    expect(listed.get_by_role("link").first).to_have_attribute("href", href)
