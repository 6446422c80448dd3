"""All tables (docs/architecture.md, "Data model").

Importing this package registers every table on ``Base.metadata``.
"""

from gaitloop.db.models.accounts import AuthSession, ServiceToken, User
from gaitloop.db.models.audit import AuditEntry
from gaitloop.db.models.exports import StudyExport, StudyExportChunk
from gaitloop.db.models.imports import StudyImport
from gaitloop.db.models.learning import Job, ModelVersion
from gaitloop.db.models.security import LoginAttempt
from gaitloop.db.models.study import (
    ChannelMap,
    Condition,
    Rating,
    Recording,
    StudySession,
    Subject,
)
from gaitloop.db.models.trials import Event, Trial, TrialStep

ROLES = ("therapist", "clinician", "researcher", "admin")
#: What the UI calls each role (GET /meta).
ROLE_LABELS: dict[str, str] = {"therapist": "Therapist", "clinician": "Clinician",
                               "researcher": "Researcher", "admin": "Administrator"}
assert tuple(ROLE_LABELS) == ROLES

__all__ = [
    "ROLES",
    "ROLE_LABELS",
    "AuditEntry",
    "AuthSession",
    "ChannelMap",
    "Condition",
    "Event",
    "Job",
    "LoginAttempt",
    "ModelVersion",
    "Rating",
    "Recording",
    "ServiceToken",
    "StudyExport",
    "StudyExportChunk",
    "StudyImport",
    "StudySession",
    "Subject",
    "Trial",
    "TrialStep",
    "User",
]
