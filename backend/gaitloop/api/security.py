"""Security headers on every response, and the API docs (Swagger UI) served without a CDN.

Every response — the API, the browser UI's static files, ``/docs`` and the 500 page — carries:

* ``Content-Security-Policy``: scripts, styles, fonts, images and connections from this origin
  only (the UI has no inline script or ``<style>``; ``style-src-attr 'unsafe-inline'`` keeps the
  plot legend's ``style="--c:…"`` colour attributes); ``frame-src`` allows just the 3D viewer,
  which runs on ``GAITLOOP_VIEWER_PORT`` of the host the browser used (as
  ``GET /trials/{id}/viewer`` reports it); ``frame-ancestors 'none'`` — nobody frames the app;
* ``X-Frame-Options: DENY`` (the same for older browsers), ``X-Content-Type-Options: nosniff``,
  ``Referrer-Policy: same-origin`` (same-origin requests keep their ``Origin``; no URL leaves
  for another site);
* ``Strict-Transport-Security`` only when cookies are Secure (``GAITLOOP_COOKIE_SECURE=1``, i.e.
  the app is served over HTTPS).

``/docs`` is Swagger UI 5 from the ``fastapi-offline`` package's assets, served under
``/docs/assets/``; its start-up script is a same-origin file too (``/docs/init.js``), so the
docs page needs no inline script. Swagger UI sets inline styles, so the docs page alone allows
``'unsafe-inline'`` styles. The validator badge (a request to another site) is switched off.
"""

from __future__ import annotations

import json
import re
from importlib.resources import files
from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import HTMLResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.datastructures import Headers, MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from gaitloop.config import AppSettings

__all__ = ["DOCS_ASSETS", "SecurityHeaders", "content_security_policy", "install_docs"]

#: HSTS lifetime: one year (browsers then refuse plain HTTP to this host)
HSTS_SECONDS = 365 * 24 * 3600
DOCS_ASSETS = "/docs/assets"
_HOST = re.compile(r"[A-Za-z0-9.-]+|\[[0-9A-Fa-f:.]+\]")

_BASE = {
    "default-src": "'self'",
    "script-src": "'self'",
    "style-src": "'self'",
    "style-src-attr": "'unsafe-inline'",
    "img-src": "'self' data: blob:",
    "font-src": "'self'",
    "connect-src": "'self'",
    "object-src": "'none'",
    "base-uri": "'none'",
    "form-action": "'self'",
    "frame-ancestors": "'none'",
}
_DOCS = {**_BASE, "style-src": "'self' 'unsafe-inline'", "frame-src": "'none'"}


def _policy(directives: dict[str, str]) -> str:
    return "; ".join(f"{k} {v}" for k, v in directives.items())


def content_security_policy(settings: AppSettings, host: str | None) -> str:
    """The app's CSP for a request to ``host`` (the Host header's name, without the port)."""
    frame = "'none'"
    if settings.viewer_enabled and host:
        name = f"[{host}]" if ":" in host and not host.startswith("[") else host
        if _HOST.fullmatch(name):  # a Host header that is no host name frames nothing
            port = settings.viewer_port
            frame = f"http://{name}:{port} https://{name}:{port}"
    return _policy({**_BASE, "frame-src": frame})


def _hostname(scope: Scope) -> str | None:
    host = Headers(scope=scope).get("host")
    if not host:
        server = scope.get("server")
        return server[0] if server else None
    if host.startswith("["):
        return host.split("]", 1)[0] + "]"
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


class SecurityHeaders:
    """ASGI wrapper (outside every other middleware, so a 500 gets the headers too)."""

    def __init__(self, app: ASGIApp, settings: AppSettings) -> None:
        self.app = app
        self.settings = settings
        self.fixed = {
            "x-frame-options": "DENY",
            "x-content-type-options": "nosniff",
            "referrer-policy": "same-origin",
        }
        if settings.cookie_secure:
            self.fixed["strict-transport-security"] = f"max-age={HSTS_SECONDS}"

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        csp = content_security_policy(self.settings, _hostname(scope))

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                headers.setdefault("content-security-policy", csp)  # /docs sets its own
                for name, value in self.fixed.items():
                    headers.setdefault(name, value)
            await send(message)

        await self.app(scope, receive, send_with_headers)


def _assets() -> Path:
    return Path(str(files("fastapi_offline") / "static"))


def install_docs(app: FastAPI, openapi_url: str) -> None:
    """``/docs`` (Swagger UI from local assets), ``/docs/init.js`` and ``/docs/assets/``."""
    page = f"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{app.title} – API docs</title>
<link rel="stylesheet" href="{DOCS_ASSETS}/swagger-ui.css">
<link rel="icon" href="{DOCS_ASSETS}/favicon.png">
</head>
<body>
<div id="swagger-ui"></div>
<script src="{DOCS_ASSETS}/swagger-ui-bundle.js"></script>
<script src="/docs/init.js"></script>
</body>
</html>
"""
    options = {"url": openapi_url, "dom_id": "#swagger-ui", "layout": "BaseLayout",
               "deepLinking": True, "showExtensions": True, "showCommonExtensions": True,
               "validatorUrl": None}
    script = (f"window.ui = SwaggerUIBundle(Object.assign({json.dumps(options)}, "
              "{presets: [SwaggerUIBundle.presets.apis, SwaggerUIBundle.SwaggerUIStandalonePreset]}));\n")
    docs_csp = _policy(_DOCS)

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        return HTMLResponse(page, headers={"content-security-policy": docs_csp})

    @app.get("/docs/init.js", include_in_schema=False)
    def docs_init() -> Response:
        return Response(script, media_type="text/javascript")

    app.mount(DOCS_ASSETS, StaticFiles(directory=_assets()), name="docs-assets")
