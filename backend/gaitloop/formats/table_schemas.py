"""The export's tables as Table Schemas: the single source of truth for their columns.

:data:`TABLES` names every table's columns in file order with their Table Schema type, unit,
description and code list (``constraints.enum``), and its primary and foreign keys;
:data:`TABLE_ORDER` is the order of the tables in a package. The exporter
(:mod:`.export_tables`), the CSV codec (:mod:`.export_csv`), the Frictionless descriptor
(:mod:`.export_package`) and the importer (:mod:`.imports`) all read the columns from here.
``subjects``, ``conditions``, ``features`` and ``ratings`` start with exactly the columns of
the tidy study format (:mod:`gaitloop.formats.tidy`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from gaitloop.core.features import FEATURE_NAMES
from gaitloop.core.phases import PHASE_CODES
from gaitloop.core.settings import SETTING_KEYS
from gaitloop.formats import tidy

__all__ = ["FIXED_KEYS", "FORMAT", "PHASE_CODES", "RESPONSES", "SETTING_UNITS", "TABLES",
           "TABLE_ORDER", "F", "columns"]

FORMAT = "gaitloop-export/1"
FIXED_KEYS = list(tidy.FIXED_KEYS)
SETTING_UNITS = dict(tidy._SETTING_UNITS)
RESPONSES = ["agree", "disagree", "unsure"]


@dataclass(frozen=True)
class F:
    """One column: name, Table Schema type, unit, description, code list."""

    name: str
    type: str
    description: str
    unit: str | None = None
    enum: Sequence[str] | None = None
    required: bool = False

    def schema(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "type": self.type,
                               "description": self.description}
        if self.type == "datetime":
            out["format"] = "any"
        if self.unit:
            out["unit"] = self.unit  # custom property (Table Schema allows extra properties)
        cons: dict[str, Any] = {}
        if self.enum is not None:
            cons["enum"] = list(self.enum)
        if self.required:
            cons["required"] = True
        if cons:
            out["constraints"] = cons
        return out


def _references(key: str, table: str) -> dict[str, Any]:
    """A Table Schema foreign key: column ``key`` refers to the same-named key of ``table``."""
    return {"fields": [key], "reference": {"resource": table, "fields": [key]}}


def _settings_fields(prefix: str = "", what: str = "") -> list[F]:
    return [F(f"{prefix}{k}", "number", f"{what}{k} (paper Table I)", SETTING_UNITS[k])
            for k in SETTING_KEYS]


_FEATURE_UNIT = {n: tidy.UNITS[n] for n in FEATURE_NAMES}

TABLES: dict[str, dict[str, Any]] = {
    "subjects": {
        "description": "Pseudonymous participants (body type and initial physiological gait).",
        "primaryKey": ["subject"],
        "fields": [
            F("subject", "string", "pseudonymous subject code", required=True),
            F("height_m", "number", "body height", "m"),
            F("mass_kg", "number", "body mass", "kg"),
            F("age_y", "integer", "age", "year"),
            F("sex", "string", "sex", enum=["female", "male", "other", "unknown"]),
            *_settings_fields("ipg_", "initial physiological gait (IPG) setting "),
            F("safety_bounds", "object", "per-setting {lo, hi} narrowed ranges (JSON)"),
            F("created_at", "datetime", "when the subject was registered (UTC)"),
        ],
    },
    "people": {
        "description": "People who rated, answered recommendations or operated sessions, by "
                       "pseudonymous code and role only.",
        "primaryKey": ["person"],
        "fields": [
            F("person", "string", "pseudonymous person code P01…", required=True),
            F("role", "string", "role", enum=["therapist", "clinician", "researcher", "admin"]),
        ],
    },
    "sessions": {
        "description": "Visits: data collection (rated conditions, Table VIII) or closed-loop "
                       "trials.",
        "primaryKey": ["session"],
        "foreignKeys": [_references("subject", "subjects")],
        "fields": [
            F("session", "integer", "export-local session number", required=True),
            F("subject", "string", "subject code", required=True),
            F("kind", "string", "session kind", enum=["data_collection", "closed_loop"]),
            F("status", "string", "session status", enum=["open", "finished", "aborted"]),
            F("protocol", "string", "protocol name (e.g. table8)"),
            F("source", "string", "where the data came from", enum=["clinic", "simulator"]),
            F("operator", "string", "person code of the operator"),
            F("ipg_settings", "object", "IPG settings used for this session (JSON, by key)"),
            F("fixed_settings", "object", "settings fixed during the session (JSON, by key)"),
            F("hardware_notes", "string", "free-text hardware notes"),
            F("started_at", "datetime", "session start (UTC)"),
            F("ended_at", "datetime", "session end (UTC)"),
        ],
    },
    "conditions": {
        "description": "One setting combination walked (a protocol set or a trial step), with "
                       "its settings and its recording's metadata.",
        "primaryKey": ["condition"],
        "foreignKeys": [_references("session", "sessions")],
        "fields": [
            F("condition", "integer", "export-local condition number", required=True),
            F("subject", "string", "subject code"),
            F("set_index", "integer", "Table VIII set number (data collection)", "1"),
            F("set_group", "string", "protocol group of the set (e.g. initial, speed, "
              "hip_rom+hip_offset); for a condition added by hand, its label"),
            *_settings_fields("", "setting "),
            F("guidance_force", "number", "guidance force (fixed)", "%"),
            F("pelvic", "number", "pelvic displacement (fixed)", "cm"),
            F("ground_truth_index", "number", "simulator ground-truth deviation index, if known",
              "1 (lower is better)"),
            F("lgps_deg", "number", "simulator gait-profile score, if known", "deg"),
            F("session", "integer", "session number"),
            F("index", "integer", "position of the condition in its session"),
            F("plan", "object", "protocol target: deviation, requested values (JSON)"),
            F("created_at", "datetime", "created (UTC)"),
            F("started_at", "datetime", "walking at these settings started (UTC)"),
            F("steady_at", "datetime", "steady state reached (UTC)"),
            F("ended_at", "datetime", "ended (UTC)"),
            F("recording_source", "string", "recording source",
              enum=["device", "upload", "simulator"]),
            F("sample_rate", "number", "recording sample rate", "Hz"),
            F("n_samples", "integer", "recording length in samples"),
            F("channels", "array", "recorded channel names (JSON list)"),
            F("sha256", "string", "SHA-256 of the stored float32 signal data"),
            F("n_cycles_left", "integer", "gait cycles used for the left leg's features"),
            F("n_cycles_right", "integer", "gait cycles used for the right leg's features"),
            F("skip_s", "number", "transient skipped before feature extraction", "s"),
        ],
    },
    "features": {
        "description": "Table II features per condition, leg and gait phase (steady state).",
        "primaryKey": ["condition", "leg", "phase"],
        "foreignKeys": [_references("condition", "conditions")],
        "fields": [
            F("condition", "integer", "condition number", required=True),
            F("leg", "string", "leg", enum=["left", "right"], required=True),
            F("phase", "string", "gait phase (HS heel strike, MS mid-stance, TO toe off, MSW "
                                 "mid-swing)", enum=list(PHASE_CODES), required=True),
            *[F(n, "number", f"feature {n} (paper Table II)", _FEATURE_UNIT[n])
              for n in FEATURE_NAMES],
        ],
    },
    "ratings": {
        "description": "One rater's rating of one phase of one condition: 1 safe, not "
                       "physiological; 2 safe, not entirely physiological; 3 safe and "
                       "physiological (paper §IV-B).",
        "primaryKey": ["condition", "rater", "phase"],
        "foreignKeys": [_references("condition", "conditions")],
        "fields": [
            F("condition", "integer", "condition number", required=True),
            F("rater", "string", "person code of the rater", required=True),
            F("phase", "string", "gait phase", enum=list(PHASE_CODES), required=True),
            F("rating", "integer", "rating 1–3", "1 (1–3)", enum=None, required=True),
            F("version", "integer", "1 + number of corrections"),
        ],
    },
    "models": {
        "description": "Trained model versions (reward + steady-state model) with their "
                       "hyperparameters, training-data snapshot and parameters.",
        "primaryKey": ["model_version"],
        "fields": [
            F("model_version", "integer", "model version number", required=True),
            F("status", "string", "status", enum=["training", "ready", "failed"]),
            F("active", "boolean", "the version new trials use"),
            F("strategy", "string", "recommendation strategy"),
            F("hyperparameters", "object", "λ1, λ2, λ3, α, β, ε, S (JSON)"),
            F("training_snapshot", "object", "which sessions (export numbers) and raters "
                                             "(person codes) trained it (JSON)"),
            F("parameters", "object", "fitted parameters (JSON, gaitloop model format)"),
            F("metrics", "object", "training metrics (JSON)"),
            F("error", "string", "training error, if it failed"),
            F("created_at", "datetime", "trained (UTC)"),
            F("activated_at", "datetime", "last activated (UTC)"),
        ],
    },
    "trials": {
        "description": "Closed-loop trials (paper §VI): one model version and strategy.",
        "primaryKey": ["trial"],
        "foreignKeys": [_references("session", "sessions")],
        "fields": [
            F("trial", "integer", "export-local trial number", required=True),
            F("session", "integer", "session number"),
            F("subject", "string", "subject code"),
            F("model_version", "integer", "model version"),
            F("strategy", "string", "recommendation strategy"),
            F("device", "string", "device", enum=["virtual", "external"]),
            F("scenario", "integer", "test scenario 1–10 (paper Table VI)"),
            F("speedup", "number", "simulation speed-up", "1"),
            F("state", "string", "trial state", enum=["running", "finished", "aborted"]),
            F("locked", "array", "settings locked by the clinician (JSON list)"),
            *_settings_fields("initial_", "initial setting "),
            F("outcome", "object", "outcome summary (JSON)"),
            F("started_at", "datetime", "start (UTC)"),
            F("finished_at", "datetime", "end (UTC)"),
        ],
    },
    "trial_steps": {
        "description": "One measurement of a trial: the recommendation made there, the answer "
                       "(✓ agree, ✗ disagree, ? unsure), the change applied after it, the sum "
                       "of the four ratings, and the stop markers of Fig. 6.",
        "primaryKey": ["trial", "index"],
        "foreignKeys": [_references("trial", "trials")],
        "fields": [
            F("trial", "integer", "trial number", required=True),
            F("index", "integer", "step index (0 = initial measurement)", required=True),
            F("condition", "integer", "condition measured at this step"),
            F("model_version", "integer", "model version that recommended"),
            F("strategy", "string", "strategy that recommended"),
            F("rec_setting", "string", "recommended setting (empty for stop)",
              enum=list(SETTING_KEYS)),
            F("rec_direction", "integer", "recommended direction: +1 increase, −1 decrease"),
            F("rec_from", "number", "recommended setting's current value (its unit)"),
            F("rec_to", "number", "recommended new value (its unit)"),
            F("rec_stop", "boolean", "the algorithm said stop (physiological) here"),
            F("recommendation", "object", "the full recommendation (JSON: Δs̃, predicted "
                                          "rewards, …)"),
            F("algorithm_stop", "boolean", "algorithm's stop marker (Fig. 6 diamond)"),
            F("response", "string", "answer to the recommendation", enum=RESPONSES),
            F("response_reason", "string", "optional free-text reason"),
            F("responder", "string", "person code of who answered"),
            F("response_at", "datetime", "answered (UTC)"),
            F("applied_source", "string", "what was applied",
              enum=["recommendation", "clinician"]),
            F("applied_setting", "string", "first changed setting (Table I order)",
              enum=list(SETTING_KEYS)),
            F("applied_from", "number", "its value before (its unit)"),
            F("applied_to", "number", "its value after (its unit)"),
            F("applied_change", "object", "all changes {setting: {from, to}} (JSON)"),
            F("applied_settings", "object", "all settings after the change (JSON)"),
            F("applied_at", "datetime", "applied (UTC)"),
            F("ratings_sum", "integer", "sum of the four phase ratings (4–12)", "1 (4–12)"),
            F("therapist_physiological", "boolean", "therapist judged the gait physiological "
                                                    "here (Fig. 6 square)"),
        ],
    },
}
TABLE_ORDER = ("subjects", "people", "sessions", "conditions", "features", "ratings", "models",
               "trials", "trial_steps")


def columns(table: str) -> list[str]:
    """The column names of ``table``, in file order."""
    return [f.name for f in TABLES[table]["fields"]]

