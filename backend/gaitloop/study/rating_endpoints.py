"""Per-phase ratings of a condition, blinded between raters."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends
from sqlalchemy.orm import Session

from gaitloop.accounts.dependencies import READ_ROLE, Principal, require_roles
from gaitloop.db.models import Rating
from gaitloop.study import ratings as rating_service
from gaitloop.study.rating_schemas import ConditionRatingsOut, RatingOut, RatingsIn, RatingsOut
from gaitloop.study.ratings import StoredRating
from gaitloop.study.session_endpoints import get_condition_or_404
from gaitloop.web.deps import get_db
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, tags=["ratings"])
rater = require_roles("therapist")
reader = require_roles("therapist", read=True)


def _out(r: Rating, username: str) -> RatingOut:
    return RatingOut(id=r.id, condition_id=r.condition_id, rater_id=r.rater_id, rater=username,
                     phase=r.phase, value=r.value, version=r.version, created_at=r.created_at,
                     updated_at=r.updated_at)


def _row(r: StoredRating, username: str) -> dict[str, Any]:
    return {"id": r.id, "condition_id": r.condition_id, "rater_id": r.rater_id, "rater": username,
            "phase": r.phase, "value": r.value, "version": r.version,
            "created_at": r.created_at, "updated_at": r.updated_at}


@router.post("/conditions/{condition_id}/ratings", response_model=RatingsOut,
             summary="Rate phases (a repeat is a correction)")
def post_ratings(condition_id: int, body: RatingsIn, principal: Principal = Depends(rater),
                 db: Session = Depends(get_db, scope="function")) -> dict[str, Any]:
    """One ``{phase, value}`` or ``{ratings: {phase: value}}``; values 1–3. A second rating of a
    phase overwrites the value, increments ``version`` and is audited (before → after)."""
    rows = rating_service.rate(db, principal, condition_id, body.as_mapping())
    # a plain dict: ``response_model`` validates and serialises it once (a model instance
    # would be built here and then validated again)
    return {"condition_id": condition_id,
            "ratings": [_row(r, principal.username) for r in rows]}


@router.get("/conditions/{condition_id}/ratings", response_model=ConditionRatingsOut,
            summary="The caller's ratings, and others' once the caller rated all four phases")
def get_ratings(condition_id: int, principal: Principal = Depends(reader),
                db: Session = Depends(get_db, scope="function")) -> ConditionRatingsOut:
    condition = get_condition_or_404(db, condition_id)
    view = rating_service.ratings_view(db, principal, condition.id,
                                       see_all=principal.role == READ_ROLE)
    others = None if view.others is None else [_out(r, name) for r, name in view.others]
    return ConditionRatingsOut(
        condition_id=condition.id, complete=view.complete, blinded=view.blinded,
        mine=[_out(r, principal.username) for r in view.mine], others=others,
    )
