"""Request dependencies: one database session per request that commits or rolls back as a whole.

Reads take no write lock: the session of a GET/HEAD request — and of a route marked with
:func:`reads_only` — is a read transaction (on SQLite ``BEGIN DEFERRED`` with ``query_only``, so
it neither waits for nor blocks writers, and a write in it fails loudly instead of queueing for
the lock). A read route that must record something (an export's audit entry) writes it in a
short transaction of its own: :func:`write_session`.
"""

from __future__ import annotations

import re
import types
from collections.abc import AsyncIterator, Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar, Union, get_args, get_origin

from fastapi import Request
from sqlalchemy.orm import Session

from gaitloop.db.engine import mark_read_only, read_only
from gaitloop.errors import DomainError
from gaitloop.web.schemas import MAX_ID

__all__ = [
    "begin_request_session",
    "check_request",
    "get_db",
    "identity_session",
    "reads_only",
    "session_reads_only",
    "write_session",
]

READ_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
_MARK = "__gaitloop_reads_only__"
F = TypeVar("F", bound=Callable[..., Any])


def _is_int(annotation: Any) -> bool:
    if annotation is int:
        return True
    return get_origin(annotation) in (Union, types.UnionType) and int in get_args(annotation)


def _int_params(route: Any) -> tuple[frozenset[str], frozenset[str]]:
    """The names of ``route``'s integer path and query parameters (its dependencies' too),
    worked out once per route and kept on it."""
    known = getattr(route, "_gaitloop_int_params", None)
    if known is None:
        path: set[str] = set()
        query: set[str] = set()
        todo = [route.dependant]
        while todo:
            dep = todo.pop()
            path.update(f.alias for f in dep.path_params if _is_int(f.field_info.annotation))
            query.update(f.alias for f in dep.query_params if _is_int(f.field_info.annotation))
            todo.extend(dep.dependencies)
        known = (frozenset(path), frozenset(query))
        route._gaitloop_int_params = known
    return known


def _too_big(text: str | None) -> bool:
    try:
        return text is not None and abs(int(text)) > MAX_ID
    except ValueError:
        return False  # not a number: the route's own validation answers 422


#: a JSON string escape of NUL that is not itself an escaped backslash followed by ``u0000``
_JSON_NUL = re.compile(rb"(?<!\\)(?:\\\\)*\\u0000")
_NUL_MESSAGE = "text must not contain NUL characters (U+0000)"


async def _refuse_nul(request: Request) -> None:
    """422 for a NUL character in a path or query parameter or in the strings of a route's JSON
    body model: no text column stores one (PostgreSQL refuses it, a 500 before; SQLite kept
    it)."""
    for name, value in [*request.path_params.items(), *request.query_params.multi_items()]:
        if "\x00" in str(value):
            raise DomainError("invalid", f"{name}: {_NUL_MESSAGE}", name)
    if (getattr(request.scope.get("route"), "body_field", None) is None
            or "json" not in request.headers.get("content-type", "")):
        return  # a route that reads its body itself (an upload) bounds and parses it itself
    body = await request.body()  # already read by FastAPI for the route's body model
    if b"\\u0000" in body and _JSON_NUL.search(body):  # the first test is a fast byte scan
        raise DomainError("invalid", f"the JSON body: {_NUL_MESSAGE}")


def _refuse_huge_ids(request: Request) -> None:
    route = request.scope.get("route")
    if getattr(route, "dependant", None) is None:
        return
    path, query = _int_params(route)
    for name in path:
        if _too_big(request.path_params.get(name)):
            noun = "step" if name == "index" else name.removesuffix("_id")
            raise DomainError("not_found", f"{noun} {request.path_params[name]} not found", name,
                              status=404)
    for name in query:
        if _too_big(request.query_params.get(name)):
            raise DomainError("invalid", f"{name}: must be between {-MAX_ID} and {MAX_ID}", name)


async def check_request(request: Request) -> None:
    """An app-wide dependency, run before each route's own: what no route can store.

    * an integer path parameter beyond :data:`MAX_ID` names no row: 404 (like any id that does
      not exist); an integer query parameter beyond it is a 422. Ids are ``Integer`` columns
      (32-bit on PostgreSQL, 64-bit on SQLite); such an id reached the database, which refused
      to compare it: a 500;
    * a NUL character in a path or query parameter or in a JSON body: 422.

    ``async`` so that it runs on the event loop, not in the worker-thread pool.
    """
    _refuse_huge_ids(request)
    await _refuse_nul(request)


def reads_only(endpoint: F) -> F:
    """Mark a non-GET route whose request session only reads (e.g. device sample ingest, which
    stores measurements in the engine's own transactions)."""
    setattr(endpoint, _MARK, True)
    return endpoint


async def get_db(request: Request) -> AsyncIterator[Session]:
    """A session committed when the route returns normally, rolled back on any exception.

    Always declare it as ``Depends(get_db, scope="function")``: then the commit happens before
    the response is sent, so a failed commit becomes an error response instead of a 2xx for
    data that was never stored. (Mixing scopes would give a request two sessions.)

    It is an ``async`` dependency on purpose: its set-up and tear-down run on the event loop, not
    in the worker-thread pool. A sync route's transaction is normally committed earlier, in the
    route's own thread (:class:`gaitloop.web.routing.TransactionRoute`), so that a request
    holding SQLite's write lock never waits for another pool thread; the commit here then has
    nothing left to do, and it is what commits for async routes. Creating a session does not
    connect.
    Whether it reads only is settled by :func:`begin_request_session`, called by the first
    dependency that queries (``current_principal``) in a worker thread — never on the loop.
    """
    factory = request.app.state.session_factory
    session: Session = factory()
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()


def begin_request_session(request: Request, session: Session) -> Session:
    """Begin the request's transaction as a read for GET/HEAD and :func:`reads_only` routes.

    Call before the session's first statement (idempotent); it connects, so call it in a
    worker thread.
    """
    if session.info.get(_MARK) is None:
        ro = request.method in READ_METHODS or getattr(request.scope.get("endpoint"), _MARK,
                                                       False)
        session.info[_MARK] = ro
        if ro:
            mark_read_only(session)
    return session


@contextmanager
def identity_session(request: Request, db: Session) -> Iterator[Session]:
    """The session to look the caller up in (cookie session or device token); call in a worker
    thread before the request's first statement.

    Usually the request's own session, begun by :func:`begin_request_session`. On SQLite a
    write request looks the caller up in a short read transaction of its own instead, so that
    its write transaction — which holds SQLite's one write lock from its first statement to the
    commit — begins in the route's own worker thread rather than in the lookup's: a request
    holding the lock must never need another worker thread, or requests queued for the lock
    could occupy every thread and wait for each other until the busy timeout. Reading the caller
    apart from the write is safe: a session revoked between the two reads as revoked a moment
    after the request.
    """
    begin_request_session(request, db)
    if session_reads_only(db) or db.get_bind().dialect.name != "sqlite":
        yield db
        return
    with read_only(request.app.state.session_factory) as lookup:
        yield lookup


def session_reads_only(session: Session) -> bool:
    """True when :func:`begin_request_session` made ``session`` a read transaction."""
    return bool(session.info.get(_MARK))


@contextmanager
def write_session(request: Request) -> Iterator[Session]:
    """A short write transaction of its own, committed on leaving the block (rolled back on an
    exception) — for the one write a read route makes."""
    with request.app.state.session_factory() as session:
        yield session
        session.commit()
