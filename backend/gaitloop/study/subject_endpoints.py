"""Subjects (``/subjects``): therapists and clinicians write, researchers read."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Query
from sqlalchemy.orm import Session

from gaitloop.accounts.dependencies import Principal, require_roles
from gaitloop.db.models import Subject
from gaitloop.study import subjects as subject_service
from gaitloop.study.subject_schemas import SubjectIn, SubjectOut, SubjectPatch
from gaitloop.web.deps import get_db
from gaitloop.web.lookup import get_or_404
from gaitloop.web.routing import TransactionRoute

router = APIRouter(route_class=TransactionRoute, prefix="/subjects", tags=["subjects"])
writer = require_roles("therapist", "clinician")
reader = require_roles("therapist", "clinician", read=True)


def get_subject_or_404(db: Session, subject_id: int) -> Subject:
    return get_or_404(db, Subject, subject_id, "subject")


def _out(s: Subject) -> SubjectOut:
    return SubjectOut(
        id=s.id, code=s.code, height_cm=s.height_cm, weight_kg=s.weight_kg,
        age_years=s.age_years, sex=s.sex, safety_bounds=s.safety_bounds or {},
        physiological_settings=s.physiological_settings, created_at=s.created_at,
    )


@router.post("", response_model=SubjectOut, status_code=201, summary="Register a subject")
def create(body: SubjectIn, principal: Principal = Depends(writer),
           db: Session = Depends(get_db, scope="function")) -> SubjectOut:
    subject = subject_service.create_subject(db, principal, body.model_dump())
    return _out(subject)


@router.get("", response_model=list[SubjectOut], summary="List subjects (by code)")
def list_(limit: int = Query(100, ge=1, le=1000), offset: int = Query(0, ge=0),
          _: Principal = Depends(reader), db: Session = Depends(get_db, scope="function")) -> list[SubjectOut]:
    return [_out(s) for s in subject_service.list_subjects(db, limit, offset)]


@router.get("/{subject_id}", response_model=SubjectOut, summary="One subject")
def get(subject_id: int, _: Principal = Depends(reader),
        db: Session = Depends(get_db, scope="function")) -> SubjectOut:
    return _out(get_subject_or_404(db, subject_id))


@router.patch("/{subject_id}", response_model=SubjectOut, summary="Change a subject")
def patch(subject_id: int, body: SubjectPatch, principal: Principal = Depends(writer),
          db: Session = Depends(get_db, scope="function")) -> SubjectOut:
    subject = get_subject_or_404(db, subject_id)
    subject_service.update_subject(db, subject, principal, body.model_dump(exclude_unset=True))
    return _out(subject)
