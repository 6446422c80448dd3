"""The web application: the FastAPI app factory that mounts every domain's router, the routes
that belong to no domain (``/health``, ``/meta``, ``/viewer``), security headers and the 3D
viewer's feed from the database.

May import: the domains, viz, web, runtime, formats, db, sim and core.
"""

from gaitloop.api.app import create_app

__all__ = ["create_app"]
