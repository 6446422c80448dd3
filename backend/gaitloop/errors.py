"""The one base of the errors the app reports to a client: :class:`DomainError`.

A service raises a :class:`DomainError` (or a subclass naming its domain) for input it refuses or
a state that does not allow the request; the HTTP layer's one handler
(:func:`gaitloop.web.errors.install_error_handlers`) turns any of them into the JSON error answer
``{"error": {"code", "message", "field"}}`` with the error's status. Nothing has been written
when one is raised: the request's unit of work rolls back.

Errors of :mod:`gaitloop.core` (``SettingsError``, ``RecordingError``, …) stay plain
``ValueError``\\ s, since core imports nothing of gaitloop; the services that call core translate
them into domain errors where they know the field and the words.
"""

from __future__ import annotations

from collections.abc import Mapping

__all__ = ["CODE_OF_STATUS", "DomainError", "code_of_status"]

#: the error code for a status when the raiser names none (``invalid`` for anything else)
CODE_OF_STATUS = {403: "forbidden", 404: "not_found", 409: "conflict", 413: "too_large"}


def code_of_status(status: int) -> str:
    """The generic code of an HTTP status: ``not_found`` for 404, ``conflict`` for 409, …"""
    return CODE_OF_STATUS.get(status, "invalid")


class DomainError(ValueError):
    """A refused request: a machine-readable ``code``, the ``message`` shown to people, the
    ``field`` at fault (a body key, parameter, column or channel; None for the request as a
    whole) and the HTTP ``status`` to answer (422 unless said otherwise: 403, 404, 409, 413, …).

    ``headers`` go on the answer (e.g. ``Retry-After``). ``str(error)`` is the message.
    """

    def __init__(self, code: str, message: str, field: str | None = None, status: int = 422,
                 *, headers: Mapping[str, str] | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.field = field
        self.status = status
        self.headers = headers
