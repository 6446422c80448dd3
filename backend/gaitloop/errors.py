"""The base of the errors services raise for bad input; the API maps them to 4xx answers."""

from __future__ import annotations

__all__ = ["ServiceError"]


class ServiceError(ValueError):
    """Input a service refuses: the message, the field at fault and the HTTP status to answer.

    ``status`` is 422 (invalid) unless a subclass or the raiser says otherwise: 403, 404, 409, 413.
    Nothing has been written when it is raised (the request's unit of work rolls back).
    """

    def __init__(self, message: str, field: str | None = None, status: int = 422) -> None:
        super().__init__(message)
        self.field = field
        self.status = status
