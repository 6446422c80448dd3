"""Every event kind the backend publishes is defined once, with its meaning, in gaitloop.runtime.events."""

from __future__ import annotations

import re
from pathlib import Path

from gaitloop.runtime.events import (
    EPHEMERAL_KINDS,
    EVENT_KINDS,
    JOB_EVENT_KINDS,
    SESSION_EVENT_KINDS,
    TRIAL_EVENT_KINDS,
)

BACKEND = Path(__file__).resolve().parents[2] / "backend" / "gaitloop"
# publish(session, stream, "kind", …), publish_core(…), publish_ephemeral(stream, "kind", …)
_CALL = re.compile(r"publish(?:_core|_ephemeral)?\((?:[^()\"]|\([^()]*\))*?,\s*\"(\w+)\"\s*,",
                   re.DOTALL)


def _published() -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for path in BACKEND.rglob("*.py"):
        for kind in _CALL.findall(path.read_text(encoding="utf-8")):
            out.setdefault(kind, set()).add(str(path.relative_to(BACKEND)))
    return out


def test_every_published_kind_is_defined() -> None:
    published = _published()
    assert {"trial_started", "job_progress", "measurement", "recording_stored"} <= set(published)
    undefined = {k: sorted(v) for k, v in published.items() if k not in EVENT_KINDS}
    assert {"stop", "recommendation"} <= EVENT_KINDS  # the trial engine's kind is a variable
    assert not undefined, f"define these kinds in runtime/events.py: {undefined}"


def test_kinds_have_one_line_meanings() -> None:
    for table in (TRIAL_EVENT_KINDS, JOB_EVENT_KINDS, SESSION_EVENT_KINDS):
        for kind, meaning in table.items():
            assert re.fullmatch(r"[a-z_]+", kind) and meaning and "\n" not in meaning, kind
    assert EPHEMERAL_KINDS <= EVENT_KINDS and "state" in TRIAL_EVENT_KINDS
