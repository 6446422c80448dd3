"""The route class every router uses: a sync route's transaction ends in the route's own thread.

FastAPI runs a sync endpoint in a worker thread and then, for a response model (also one
inferred from the return annotation), validates the result in *another* worker thread before the
function-scoped dependencies — :func:`gaitloop.web.deps.get_db`'s commit — run on the event loop.
A write transaction would therefore span two thread hops, and on SQLite it holds the database's
one write lock all that time. Under a burst of write requests every worker thread can end up
waiting for that lock while the request holding it waits for a thread to validate its response:
nothing moves until the writer queue times out (seen with 50 live trials and a pool of 12
threads; with the pool of 100 it takes 100 concurrent writes).

:class:`TransactionRoute` wraps each sync endpoint that takes the request session so that the
session is committed in the endpoint's thread as soon as it returns (a raised exception still
rolls back, in :func:`~gaitloop.web.deps.get_db`). The session's objects are then detached, so
anything the serialisation would load lazily fails loudly instead of silently opening a second
transaction. ``get_db``'s own commit finds nothing left to do.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from typing import Any

from fastapi import params
from fastapi.routing import APIRoute
from sqlalchemy.orm import Session

from gaitloop.web.deps import get_db
from gaitloop.web.schemas import ErrorOut

__all__ = ["ERROR_RESPONSES", "TransactionRoute", "commit_in_route_thread"]

#: the error answers every route documents (a route's own ``responses=`` entries come on top)
ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    "4XX": {"model": ErrorOut, "description": "refused: the error's code, message and field; "
                                              "nothing was changed"},
    "5XX": {"model": ErrorOut, "description": "internal error (with a reference id), database "
                                              "unavailable or disk full; nothing was changed"},
}


def _session_parameters(endpoint: Callable[..., Any]) -> list[str]:
    return [name for name, p in inspect.signature(endpoint).parameters.items()
            if isinstance(p.default, params.Depends) and p.default.dependency is get_db]


def commit_in_route_thread(endpoint: Callable[..., Any]) -> Callable[..., Any]:
    """``endpoint`` (sync, taking ``Depends(get_db)``) made to commit its session before it
    returns; other endpoints are returned unchanged."""
    if inspect.iscoroutinefunction(endpoint):
        return endpoint  # runs on the loop, as does get_db's commit: no hop in between
    names = _session_parameters(endpoint)
    if not names:
        return endpoint

    @functools.wraps(endpoint)  # FastAPI reads the signature through __wrapped__
    def run(*args: Any, **kwargs: Any) -> Any:
        result = endpoint(*args, **kwargs)
        for name in names:
            session: Session = kwargs[name]
            session.commit()
            session.expunge_all()
        return result

    return run


class TransactionRoute(APIRoute):
    """An :class:`~fastapi.routing.APIRoute` whose sync endpoint commits in its own thread, and
    which documents the one error shape (:data:`ERROR_RESPONSES`)."""

    def __init__(self, path: str, endpoint: Callable[..., Any], **kwargs: Any) -> None:
        kwargs["responses"] = {**ERROR_RESPONSES, **(kwargs.get("responses") or {})}
        super().__init__(path, commit_in_route_thread(endpoint), **kwargs)
