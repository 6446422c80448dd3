"""Live events: persisted in the ``events`` table (replayable by id) and signalled on a bus.

A *persisted* event is a row; its autoincrement id is the Server-Sent-Events id, so a client that
reconnects with ``Last-Event-ID`` gets exactly what it missed — the database is the source of
truth. After the row commits, the bus carries the whole event (:class:`Persisted`, its JSON encoded
once) to the subscribers, so connected clients are served from memory; they read the table only
to replay on connect, on a bare :class:`Wake` (an event too large for a NOTIFY, a listener that
reconnected, a queue that overflowed) and on a slow fallback poll (events written by another
process that has no bus to this one, e.g. a SQLite job worker). An *ephemeral* event (decimated
signals for live plots) goes over the bus only and carries no id: losing a few plot samples on
reconnect is harmless.

Buses: :class:`InProcessBus` for the embedded single-process deployment; with PostgreSQL,
:class:`gaitloop.runtime.pg_bus.PostgresBus` carries the signals between app workers through
LISTEN/NOTIFY.
"""

from __future__ import annotations

import asyncio
import json
import logging
import os
import threading
import uuid
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Protocol

from sqlalchemy import bindparam, func, insert, select, text
from sqlalchemy.orm import Session

from gaitloop.db.hooks import on_commit
from gaitloop.db.models import Event

__all__ = [
    "EPHEMERAL_KINDS",
    "EVENT_KINDS",
    "JOB_EVENT_KINDS",
    "MODELS_STREAM",
    "SESSION_EVENT_KINDS",
    "TRIAL_EVENT_KINDS",
    "CallbackSubscription",
    "Ephemeral",
    "EventBus",
    "InProcessBus",
    "Persisted",
    "Subscription",
    "ThreadSubscription",
    "Wake",
    "configure_bus",
    "encode_payload",
    "events_after",
    "get_bus",
    "job_stream",
    "last_event_id",
    "publish",
    "publish_core",
    "publish_ephemeral",
    "subscribe_callback",
    "subscribe_thread",
    "trial_stream",
]

log = logging.getLogger("gaitloop.events")

MODELS_STREAM = "models"
PG_CHANNEL = "gaitloop_events"
MAX_NOTIFY_BYTES = 7900  # PostgreSQL's NOTIFY payload limit is 8000 bytes
_origin: tuple[int, str] = (0, "")

TRIAL_EVENT_KINDS: MappingProxyType[str, str] = MappingProxyType({
    "state": "The full trial state: the first event of a connection without Last-Event-ID.",
    "trial_started": "The trial started with its initial settings.",
    "measured": "The walk was measured; the recommendation follows once the walk is rated.",
    "recommendation": "The strategy proposes one change of one setting.",
    "stop": "The strategy stops; the recommendation's reason says why.",
    "response_logged": "The clinician answered the recommendation (✓, ✗ or ?).",
    "settings_applied": "New settings were applied; the next step's walk starts.",
    "device_settings": "The robot reported the settings it runs.",
    "device_resumed": "The virtual device walks the trial again, from its current settings, "
                      "after the app process that walked it stopped.",
    "ratings_logged": "The therapist's ratings of the walk were saved.",
    "physiological": "The therapist marked the gait physiological.",
    "trial_finished": "The trial ended (finished or aborted).",
    "measurement_failed": "The walk's signals were unusable; the walk is measured again.",
    "recording_failed": "A step's recording could not be stored.",
    "measurement": "Live joint angles for the plots (not stored, not replayed).",
})
"""Every event kind of a trial stream (``trial:{id}``) → what it means, in one line."""

JOB_EVENT_KINDS: MappingProxyType[str, str] = MappingProxyType({
    "job_progress": "The job's state and progress changed.",
    "model_ready": "The training job stored a new model version.",
    "model_activated": "A model version became the active one.",
})
"""The event kinds of job streams (``job:{id}``) and the models stream → meaning."""

SESSION_EVENT_KINDS: MappingProxyType[str, str] = MappingProxyType({
    "measurement": TRIAL_EVENT_KINDS["measurement"],
    "recording_stored": "A walk's recording was stored for its condition.",
})
"""The event kinds of a data-collection session's stream → meaning."""

EVENT_KINDS: frozenset[str] = frozenset(TRIAL_EVENT_KINDS) | frozenset(JOB_EVENT_KINDS) | frozenset(
    SESSION_EVENT_KINDS)
"""Every kind any stream carries (what :func:`publish` and its siblings may be given)."""

EPHEMERAL_KINDS: frozenset[str] = frozenset({"measurement"})
"""Kinds sent over the bus only: no id, not replayed after a reconnect."""


def origin() -> str:
    """A token naming this process (new after a fork), so its listener can skip what the
    process already delivered to its own subscribers."""
    global _origin
    pid = os.getpid()
    if _origin[0] != pid:
        _origin = (pid, f"{pid:x}{uuid.uuid4().hex[:8]}")
    return _origin[1]


def trial_stream(trial_id: int) -> str:
    return f"trial:{trial_id}"


def job_stream(job_id: int) -> str:
    return f"job:{job_id}"


def encode_payload(payload: Any) -> str:
    """An event's SSE ``data`` (compact JSON); encoded once per event, not once per client."""
    return json.dumps(payload, separators=(",", ":"), default=str)


@dataclass(frozen=True)
class Wake:
    """New persisted events exist on ``stream``: re-query the table."""

    stream: str


@dataclass(frozen=True)
class Persisted(Wake):
    """A committed event row, carried whole (a subscriber that re-reads the table may treat it
    as a :class:`Wake`; it is one). ``prev`` is the id of the stream's event before it (0 if
    none), so a subscriber knows whether it has everything up to this one or must read the
    table first (events written by a process with no bus to this one)."""

    id: int
    prev: int
    kind: str
    payload: dict[str, Any]
    data: str  # encode_payload(payload)


@dataclass(frozen=True)
class Ephemeral:
    stream: str
    kind: str
    payload: dict[str, Any]
    data: str | None = None  # encode_payload(payload), if already encoded

    def encoded(self) -> str:
        return self.data if self.data is not None else encode_payload(self.payload)


class Subscription:
    """A queue that receives :class:`Wake` / :class:`Ephemeral` items for some streams.

    Safe to feed from any thread; consumed from the asyncio loop that created it.
    """

    def __init__(self, streams: Iterable[str], maxsize: int = 1000) -> None:
        self.streams = frozenset(streams)
        self.loop = asyncio.get_running_loop()
        self.queue: asyncio.Queue[Wake | Ephemeral] = asyncio.Queue(maxsize=maxsize)
        self.lagged = False  # a persisted event was dropped: the consumer must re-read the table

    def deliver(self, item: Wake | Ephemeral) -> None:
        def put() -> None:
            if self.queue.full():
                if isinstance(item, Ephemeral):
                    return  # a slow client loses plot samples, never persisted events
                self.lagged = True  # ... which it re-reads from the table instead
                return
            self.queue.put_nowait(item)

        try:
            self.loop.call_soon_threadsafe(put)
        except RuntimeError:  # loop closed: the client has gone
            pass

    async def get(self, timeout: float) -> Wake | Ephemeral | None:
        """The next item, waiting up to ``timeout`` seconds; None if none came."""
        if not self.queue.empty():
            return self.queue.get_nowait()
        try:
            return await asyncio.wait_for(self.queue.get(), timeout)
        except TimeoutError:
            return None


class ThreadSubscription:
    """A subscriber for worker threads: :meth:`wait` returns when a stream has news.

    Only wake-ups are kept (ephemeral events are dropped); the thread re-reads the table.
    """

    def __init__(self, streams: Iterable[str]) -> None:
        self.streams = frozenset(streams)
        self._flag = threading.Event()

    def deliver(self, item: Wake | Ephemeral) -> None:
        if isinstance(item, Wake):
            self._flag.set()

    def pending(self) -> bool:
        """True (and cleared) if a wake-up arrived since the last call."""
        if self._flag.is_set():
            self._flag.clear()
            return True
        return False

    def wait(self, timeout: float) -> bool:
        woke = self._flag.wait(timeout)
        self._flag.clear()
        return woke


class CallbackSubscription:
    """Calls ``callback(item)`` for every :class:`Wake` and :class:`Ephemeral` of ``streams``.

    The callback runs on the publishing thread (a device thread, an API worker or the bus
    listener), so it must be quick and must not block: hand the item to your own thread.
    An exception in the callback is logged and never reaches the publisher.
    """

    def __init__(self, streams: Iterable[str], callback: Callable[[Wake | Ephemeral], None]) -> None:
        self.streams = frozenset(streams)
        self.callback = callback

    def deliver(self, item: Wake | Ephemeral) -> None:
        try:
            self.callback(item)
        except Exception:  # a subscriber's bug must not break the publisher
            log.exception("event callback failed for %s", item.stream)


class EventBus(Protocol):
    registry: _Registry
    fallback_poll_s: float

    def subscribe(self, streams: Iterable[str]) -> Subscription: ...
    def unsubscribe(self, sub: Subscription) -> None: ...
    def wake(self, session: Session, streams: Sequence[str]) -> None:
        """Arrange for subscribers of ``streams`` to be woken once ``session`` commits."""
    def announce(self, session: Session, item: Persisted) -> None:
        """Deliver ``item`` (flushed, not yet committed) to this process's subscribers once
        ``session`` commits; never if it rolls back."""
    def send_ephemeral(self, stream: str, kind: str, payload: dict[str, Any]) -> None: ...
    def close(self) -> None: ...


class _Registry:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._subs: set[Subscription | ThreadSubscription | CallbackSubscription] = set()

    def add(self, sub: Subscription | ThreadSubscription | CallbackSubscription) -> None:
        with self._lock:
            self._subs.add(sub)

    def remove(self, sub: Subscription | ThreadSubscription | CallbackSubscription) -> None:
        with self._lock:
            self._subs.discard(sub)

    def dispatch(self, item: Wake | Ephemeral) -> None:
        with self._lock:
            targets = [s for s in self._subs if item.stream in s.streams]
        for s in targets:
            s.deliver(item)

    def wake_all(self) -> None:
        """Every subscriber re-reads the table (signals may have been lost, e.g. a listener's
        connection dropped)."""
        with self._lock:
            targets = list(self._subs)
        for s in targets:
            for stream in s.streams:
                s.deliver(Wake(stream))

    def __len__(self) -> int:
        return len(self._subs)


class RegistryBus:
    """What every bus shares: the process's subscribers and how they (un)subscribe.

    ``fallback_poll_s``: how often an SSE stream re-reads the table without news. In-process
    (SQLite) 2 s — a job worker is another process with no bus to the app, its events are found
    only so. PostgreSQL delivers every NOTIFY to a connected listener (and a listener that
    reconnects wakes every stream), so there the poll is only a last resort.
    """

    fallback_poll_s = 2.0

    def __init__(self) -> None:
        self.registry = _Registry()

    def subscribe(self, streams: Iterable[str]) -> Subscription:
        sub = Subscription(streams)
        self.registry.add(sub)
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        self.registry.remove(sub)


    def wake(self, session: Session, streams: Sequence[str]) -> None:
        """Wake this process's subscribers of ``streams`` once ``session`` commits."""
        items = [Wake(s) for s in dict.fromkeys(streams)]

        def dispatch() -> None:
            for i in items:
                self.registry.dispatch(i)

        on_commit(session, dispatch)

    def announce(self, session: Session, item: Persisted) -> None:
        """Hand ``item`` to this process's subscribers once ``session`` commits (other
        processes, if any, learn of it from the NOTIFY that ``publish`` issued)."""
        on_commit(session, lambda: self.registry.dispatch(item))


class InProcessBus(RegistryBus):
    """Signals within one process (the embedded SQLite deployment)."""

    def send_ephemeral(self, stream: str, kind: str, payload: dict[str, Any]) -> None:
        self.registry.dispatch(Ephemeral(stream, kind, payload, encode_payload(payload)))

    def close(self) -> None:
        pass


_bus: EventBus = InProcessBus()


def configure_bus(bus: EventBus) -> EventBus:
    """Install the process-wide bus (the app does this at start-up); returns the previous one."""
    global _bus
    previous, _bus = _bus, bus
    return previous


def get_bus() -> EventBus:
    return _bus


def subscribe_thread(streams: Iterable[str]) -> ThreadSubscription:
    """Register a thread-side subscriber on the current bus (unsubscribe via ``get_bus()``)."""
    sub = ThreadSubscription(streams)
    _bus.registry.add(sub)
    return sub


def subscribe_callback(
    streams: Iterable[str], callback: Callable[[Wake | Ephemeral], None]
) -> CallbackSubscription:
    """Register a callback subscriber on the current bus (remove it via ``get_bus().registry``)."""
    sub = CallbackSubscription(streams, callback)
    _bus.registry.add(sub)
    return sub


def publish(session: Session, stream: str, kind: str, payload: dict[str, Any]) -> Event:
    """Add a persisted event in the caller's transaction; subscribers get it after commit."""
    prev = last_event_id(session, stream)
    ev = Event(stream=stream, kind=kind, payload=payload)
    session.add(ev)
    session.flush()
    _signal(session, Persisted(stream, ev.id, prev, kind, payload, encode_payload(payload)))
    return ev


_LAST_ID = select(func.max(Event.id)).where(Event.stream == bindparam("stream"))
_INSERT = insert(Event).returning(Event.id)  # built once: the trial engine's hot path
_NOTIFY = text("SELECT pg_notify(:c, :p)")


def publish_core(session: Session, stream: str, kind: str, payload: dict[str, Any]) -> Persisted:
    """:func:`publish` with two Core statements and no ORM object (nothing to flush): for a
    hot path that writes its change with Core too. Same row, same signals."""
    conn = session.connection()
    prev = int(conn.execute(_LAST_ID, {"stream": stream}).scalar() or 0)
    eid = int(conn.execute(_INSERT, {"stream": stream, "kind": kind, "payload": payload}
                           ).scalar_one())
    item = Persisted(stream, eid, prev, kind, payload, encode_payload(payload))
    _signal(session, item)
    return item


def _signal(session: Session, item: Persisted) -> None:
    if session.get_bind().dialect.name == "postgresql":
        # Delivered by PostgreSQL at commit to every process's listener (dropped on rollback),
        # whatever bus this process runs (a job worker has none of its own).
        session.execute(_NOTIFY, {"c": PG_CHANNEL, "p": notification(item)})
    _bus.announce(session, item)


def notification(item: Persisted) -> str:
    """The NOTIFY payload for a persisted event: ``P<origin> <id> <prev> <kind> <stream>\n<data>``,
    or ``W<stream>`` (re-read the table) when the event is too large for NOTIFY."""
    body = f"P{origin()} {item.id} {item.prev} {item.kind} {item.stream}\n{item.data}"
    return body if len(body.encode()) <= MAX_NOTIFY_BYTES else "W" + item.stream


def publish_ephemeral(stream: str, kind: str, payload: dict[str, Any]) -> None:
    """Send an event that is not stored (live plot data)."""
    _bus.send_ephemeral(stream, kind, payload)


REPLAY_PAGE = 500  # events per replay query


def events_after(
    session: Session, stream: str, after_id: int, limit: int = REPLAY_PAGE
) -> list[Event]:
    """Persisted events of ``stream`` with id > ``after_id``, oldest first."""
    q = (
        select(Event)
        .where(Event.stream == stream, Event.id > after_id)
        .order_by(Event.id)
        .limit(limit)
    )
    return list(session.scalars(q))


def last_event_id(session: Session, stream: str) -> int:
    return int(session.scalar(select(func.max(Event.id)).where(Event.stream == stream)) or 0)
