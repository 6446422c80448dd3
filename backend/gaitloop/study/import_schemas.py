"""Schemas of study imports: the import's state, with its job and the problems of a refused one."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel

from gaitloop.learning.schemas import JobOut

__all__ = ["ProblemOut", "StudyImportOut"]


class ProblemOut(BaseModel):
    row: int | None
    column: str | None
    message: str


class StudyImportOut(BaseModel):
    id: int
    filename: str
    status: str
    summary: dict[str, Any] | None
    problems: list[ProblemOut] | None
    created_by_id: int | None
    created_at: str | None
    finished_at: str | None
    job: JobOut | None
