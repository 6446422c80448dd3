"""The job progress line (components/job-progress.js) said the status twice — "Done · 100 % ·
done" — because the server's lifecycle messages ("queued", "started", "done", "failed",
runtime/jobs.py) were appended to the status word; it shows the message only when it adds
something (a progress message such as "loading training data", or the error)."""

from __future__ import annotations

import pytest

from tests.browser.conftest import sign_in

pytestmark = pytest.mark.browser

RENDER = """async (jobs) => {
  const { jobProgress } = await import('/js/components/job-progress.js');
  const p = jobProgress();
  document.body.append(p.el);
  const out = jobs.map((job) => { p.update(job); return p.el.querySelector('[data-testid="job-text"]').textContent; });
  p.el.remove();
  return out;
}"""


def test_the_job_line_says_the_status_once(app_server, page) -> None:  # type: ignore[no-untyped-def]
    sign_in(page, app_server, "researcher")
    jobs = [
        {"id": 7, "status": "queued", "progress": 0, "message": "queued"},
        {"id": 7, "status": "running", "progress": 0, "message": "started"},
        {"id": 7, "status": "running", "progress": 0.02, "message": "loading training data"},
        {"id": 7, "status": "succeeded", "progress": 1, "message": "done"},
        {"id": 8, "status": "failed", "progress": 0.3, "message": "failed", "error": "no ratings"},
        {"id": 9, "status": "succeeded", "progress": 1, "message": "Done"},
        {"id": 9, "status": "succeeded", "progress": 1, "message": "demo study ready"},
    ]
    assert page.evaluate(RENDER, jobs) == [
        "Job 7: Queued · 0 %",
        "Job 7: Running · 0 %",
        "Job 7: Running · 2 % · loading training data",
        "Job 7: Done · 100 %",
        "Job 8: Failed · 30 % — no ratings",
        "Job 9: Done · 100 %",
        "Job 9: Done · 100 % · demo study ready",
    ]
