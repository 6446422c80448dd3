"""Where the 3D viewer of a trial is: the URL the clinician view puts in its iframe."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request
from sqlalchemy.orm import Session

from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.api.schemas import ViewerOut
from gaitloop.db.models import Trial
from gaitloop.viz.viewer import viewer_url, ws_path
from gaitloop.web.deps import get_db
from gaitloop.web.lookup import get_or_404
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, prefix="/trials", tags=["viewer"])
_read = require_roles("clinician", "therapist", read=True)  # as the trial routes


@router.get("/{trial_id}/viewer", response_model=ViewerOut,
            summary="URL of the trial's 3D view (viser) for an iframe")
def trial_viewer(trial_id: int, request: Request, db: Session = Depends(get_db, scope="function"),
                 _: Principal = Depends(_read)) -> ViewerOut:
    """``{"enabled", "url", "trial_id", "port", "websocket_path"}``.

    The host is the one the browser used to reach the API (``request.url.hostname``); the port is
    ``GAITLOOP_VIEWER_PORT``. ``url`` opens the viewer on this trial: viser's page connects its
    websocket to the ``websocket`` query parameter, whose path ``/trial/<id>`` selects the trial.
    With ``enabled`` false (``GAITLOOP_VIEWER_ENABLED=0``) the UI should show no iframe.
    """
    get_or_404(db, Trial, trial_id, "trial")
    settings = request.app.state.settings
    host = request.url.hostname or "127.0.0.1"
    scheme = "https" if request.url.scheme == "https" else "http"
    return ViewerOut(enabled=bool(settings.viewer_enabled),
                     url=viewer_url(host, settings.viewer_port, trial_id, scheme),
                     trial_id=trial_id, port=settings.viewer_port,
                     websocket_path=ws_path(trial_id))
