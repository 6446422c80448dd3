"""One error model: every refusal a service raises is a DomainError, and one handler answers any
of them with ``{"error": {"code", "message", "field"}}``, its status and its headers."""

from __future__ import annotations

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from gaitloop import errors
from gaitloop.accounts.sign_in import AuthError, RateLimited
from gaitloop.accounts.users import AccountError
from gaitloop.errors import DomainError
from gaitloop.exports.study_tables import FilterError, parse_filter
from gaitloop.formats.recording_files import UploadError, with_file_name
from gaitloop.learning.datasets import TrainingDataError
from gaitloop.learning.evaluation_job import EvaluationError
from gaitloop.learning.model_versions import ModelError
from gaitloop.study.channel_maps import ChannelMapError, ChannelMapNotFound
from gaitloop.study.manifest import Problem, StudyImportError
from gaitloop.study.package_import import ImportError_
from gaitloop.study.ratings import RatingError
from gaitloop.study.sessions import SessionError
from gaitloop.study.subjects import SubjectError
from gaitloop.trials.actions import TrialError
from gaitloop.trials.replay import ReplayError
from gaitloop.web import errors as web_errors
from gaitloop.web.errors import install_error_handlers

SERVICE_ERRORS = [AccountError, AuthError, ChannelMapError, ChannelMapNotFound, EvaluationError,
                  FilterError, ImportError_, ModelError, RateLimited, RatingError, ReplayError,
                  SessionError, StudyImportError, SubjectError, TrainingDataError, TrialError,
                  UploadError]


@pytest.mark.parametrize("cls", SERVICE_ERRORS, ids=lambda c: c.__name__)
def test_every_service_error_is_a_domain_error(cls: type) -> None:
    assert issubclass(cls, DomainError)


def test_there_is_one_base() -> None:
    assert not hasattr(errors, "ServiceError")
    assert not hasattr(web_errors, "APIError")


def _answer(exc: Exception) -> tuple[int, dict, dict[str, str]]:
    app = FastAPI()
    install_error_handlers(app)

    @app.get("/boom")
    def boom() -> None:
        raise exc

    res = TestClient(app).get("/boom")
    return res.status_code, res.json(), dict(res.headers)


def test_the_handler_answers_code_message_field_and_status() -> None:
    status, body, _ = _answer(TrialError("stop", "the recommendation is to stop; choose "
                                                 "settings to apply", "settings", status=409))
    assert status == 409
    assert body == {"error": {"code": "stop", "message": "the recommendation is to stop; "
                                                         "choose settings to apply",
                              "field": "settings"}}


def test_a_rate_limited_login_carries_retry_after() -> None:
    status, body, headers = _answer(RateLimited(42, "username"))
    assert status == 429
    assert body["error"] == {"code": "rate_limited", "field": None,
                             "message": "too many failed sign-ins for this username; try again "
                                        "in 42 s"}
    assert headers["retry-after"] == "42"


def test_codes_follow_the_status_where_the_raiser_names_none() -> None:
    assert UploadError("bad row").code == "invalid_recording"
    assert UploadError("recorded already", "condition_id", status=409).code == "conflict"
    missing = with_file_name(ChannelMapNotFound("channel_map_name: no saved channel map"), "a.csv")
    assert (missing.code, missing.status, missing.field) == ("not_found", 404, "channel_map_name")
    assert str(missing) == "a.csv: channel_map_name: no saved channel map"
    refused = StudyImportError("m.csv", [Problem("bad", row=3, column="subject")])
    assert (refused.code, refused.status, refused.field) == ("invalid", 422, "manifest")


def test_a_bad_filter_names_its_field() -> None:
    with pytest.raises(FilterError) as err:
        parse_filter("yesterday")
    assert (err.value.code, err.value.field, err.value.status) == ("invalid", "date_from", 422)
    assert str(err.value) == err.value.message == "date_from must be an ISO date or date-time"
