"""The API's contract as OpenAPI states it: every route declares what it answers, and the
document is valid OpenAPI.

A JSON route declares a response model (``response_model=`` or a return annotation FastAPI
uses) made of pydantic models, not a bare ``dict``; a route that answers with a file, a stream,
HTML, Server-Sent Events or no body declares its ``response_class`` and documents the media
type of its success answer (``responses=``, or the class's own media type).
"""

from __future__ import annotations

import types
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi import FastAPI
from fastapi.datastructures import DefaultPlaceholder
from fastapi.responses import JSONResponse
from fastapi.routing import APIRoute, iter_route_contexts
from openapi_spec_validator import validate
from pydantic import BaseModel

from gaitloop.api import create_app
from gaitloop.config import AppSettings

API = "/api/v1"


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[FastAPI]:
    """The app as served; building it (and its OpenAPI document) connects to no database."""
    tmp: Path = tmp_path_factory.mktemp("contract")
    app = create_app(AppSettings(database_url=f"sqlite:///{tmp / 'contract.db'}",
                                 data_dir=tmp / "data"))
    yield app
    app.state.engine.dispose()


def _api_routes(app: FastAPI) -> list[Any]:
    """Every API route (under /api/v1) with its effective settings, included routers too."""
    return [r for r in iter_route_contexts(app.routes)
            if isinstance(r.original_route, APIRoute) and r.path.startswith(API)]


def _name(route: Any) -> str:
    return f"{'/'.join(sorted(route.methods))} {route.path}"


def _explicit_class(route: Any) -> type | None:
    """The ``response_class`` a route declared, or None for FastAPI's default (JSON)."""
    return None if isinstance(route.response_class, DefaultPlaceholder) else route.response_class


def _typed(model: Any) -> bool:
    """A pydantic model, or a list / union / mapping of them: not a bare ``dict`` or ``Any``."""
    if isinstance(model, type) and issubclass(model, BaseModel):
        return True
    origin, args = typing.get_origin(model), typing.get_args(model)
    if origin in (list, tuple, set) and args:
        return all(_typed(a) for a in args if a is not Ellipsis)
    if origin is dict and len(args) == 2:
        return _typed(args[1])
    if origin in (typing.Union, types.UnionType):
        return all(_typed(a) for a in args if a is not type(None))
    return False


def _non_json(route: Any) -> bool:
    cls = _explicit_class(route)
    return cls is not None and not issubclass(cls, JSONResponse)


def test_the_api_has_routes(app: FastAPI) -> None:
    assert len(_api_routes(app)) > 50  # the walk below reaches the included routers


def test_every_route_declares_a_response_model_or_a_non_json_response_class(
        app: FastAPI) -> None:
    missing = [_name(r) for r in _api_routes(app) if r.response_model is None and not _non_json(r)]
    assert not missing, f"routes without a response model or a non-JSON response_class: {missing}"


def test_response_models_are_typed_not_bare_dicts(app: FastAPI) -> None:
    untyped = [f"{_name(r)} → {r.response_model}" for r in _api_routes(app)
               if r.response_model is not None and not _typed(r.response_model)]
    assert not untyped, f"routes whose response model is not a pydantic model: {untyped}"


def test_non_json_routes_document_their_media_type(app: FastAPI) -> None:
    """A file, stream, HTML or SSE route says what it sends (204 routes send nothing)."""
    paths = app.openapi()["paths"]
    undocumented = []
    for r in _api_routes(app):
        if not _non_json(r) or r.status_code == 204:
            continue
        for method in r.methods:
            answers = paths[r.path_format][method.lower()]["responses"]
            ok = answers.get(str(r.status_code or 200), {})
            if not ok.get("content"):
                undocumented.append(_name(r))
    assert not undocumented, f"non-JSON routes without a documented media type: {undocumented}"


def test_the_openapi_document_is_valid(app: FastAPI) -> None:
    spec = app.openapi()
    validate(spec)  # raises OpenAPIValidationError naming the first problem
    assert spec["openapi"].startswith("3.")
    assert all(p.startswith(API) for p in spec["paths"])
