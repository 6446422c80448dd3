"""A minimal Server-Sent Events reader for tests (httpx streaming)."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import httpx


@dataclass
class SSE:
    event: str
    data: Any
    id: str | None


def iter_sse(response: httpx.Response) -> Iterator[SSE]:
    event, data, eid = "message", [], None
    for line in response.iter_lines():
        if line == "":
            if data:
                raw = "\n".join(data)
                try:
                    payload = json.loads(raw)
                except ValueError:
                    payload = raw
                yield SSE(event, payload, eid)
            event, data, eid = "message", [], None
        elif line.startswith(":"):
            yield SSE("comment", line[1:].strip(), None)  # keep-alive: lets readers check time
        else:
            name, _, value = line.partition(":")
            value = value.removeprefix(" ")
            if name == "event":
                event = value
            elif name == "data":
                data.append(value)
            elif name == "id":
                eid = value


# Last-Event-ID for a first connection that must not miss what was committed before it: every
# persisted event of the stream is replayed. Without it, the stream opens with a ``state``
# snapshot, and an event committed before the snapshot (a fast virtual device's recommendation,
# say) is in that state rather than sent as an event.
FROM_START = "0"


def collect_until(
    client: httpx.Client, url: str, until: set[str], *, timeout_s: float = 60.0,
    last_event_id: str | None = None, skip: set[str] = frozenset({"measurement"}),
) -> list[SSE]:
    """Events from ``url`` until one whose kind is in ``until`` (inclusive) or the timeout."""
    headers = {"Accept": "text/event-stream"}
    if last_event_id is not None:
        headers["Last-Event-ID"] = last_event_id
    out: list[SSE] = []
    deadline = time.monotonic() + timeout_s
    with client.stream("GET", url, headers=headers, timeout=httpx.Timeout(timeout_s)) as res:
        assert res.status_code == 200, res.read()
        for ev in iter_sse(res):
            if time.monotonic() > deadline:
                break
            if ev.event == "comment":
                continue
            if ev.event not in skip:
                out.append(ev)
            if ev.event in until:
                return out
    raise AssertionError(f"none of {until} within {timeout_s} s; got {[e.event for e in out]}")
