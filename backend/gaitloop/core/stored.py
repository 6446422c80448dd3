"""Typed stored forms: how the method's persisted objects are validated and written as JSON.

A trained model (``TrainedModel``, stored in the ``models`` table) and its parts are frozen
dataclasses; their stored JSON form is described by the dataclasses' annotations and read and
written with pydantic (:class:`StoredForm`, a ``TypeAdapter``), with these rules:

* unknown keys are refused (``extra="forbid"``), naming the key and where it is;
* numpy arrays (:data:`FloatArray`, :data:`FloatVector`, :data:`FloatMatrix`) are validated as
  float64 arrays of the stated number of dimensions and written as nested lists
  (``ndarray.tolist``, so floats keep ``float.__repr__`` precision);
* NaN and ±inf floats are written as the JSON constants ``NaN`` / ``Infinity``, as
  ``json.dumps`` always did (an untrained reward model's ``objective`` is NaN);
* a top-level form carries a format version (:class:`Versioned`): another version is refused in
  words that name both versions.

Any problem is a :class:`StoredFormatError` (a ``ValueError``) with a one-line message.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Annotated, Any, Generic, TypeVar

import numpy as np
from pydantic import (
    ConfigDict,
    Field,
    GetCoreSchemaHandler,
    GetJsonSchemaHandler,
    PlainSerializer,
    PlainValidator,
    TypeAdapter,
    ValidationError,
)
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import PydanticCustomError, core_schema

__all__ = [
    "OMIT_NONE",
    "STORED_CONFIG",
    "FloatArray",
    "FloatMatrix",
    "FloatVector",
    "Int",
    "NDArraySpec",
    "Number",
    "StoredForm",
    "StoredFormatError",
    "Versioned",
]

STORED_CONFIG = ConfigDict(extra="forbid", ser_json_inf_nan="constants")
"""``__pydantic_config__`` of every stored dataclass."""

T = TypeVar("T")


class StoredFormatError(ValueError):
    """Stored JSON that this version cannot read (another format, unknown or missing keys, bad
    values)."""


@dataclass(frozen=True)
class NDArraySpec:
    """Annotation metadata of a numpy array field: validated as a float64 array with ``ndim``
    dimensions (None: any number, at least one) from (nested) lists or arrays, written as
    nested lists (``ndarray.tolist``)."""

    ndim: int | None = None

    def validate(self, value: Any) -> np.ndarray:
        try:
            a = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"expected an array of numbers, got {type(value).__name__}") from None
        if self.ndim is None and a.ndim == 0:
            raise ValueError("expected an array, got a single value")
        if self.ndim is not None and a.ndim != self.ndim:
            raise ValueError(f"expected a {self.ndim}-dimensional array, got shape {a.shape}")
        return a

    def __get_pydantic_core_schema__(self, source: Any, handler: GetCoreSchemaHandler
                                     ) -> core_schema.CoreSchema:
        return core_schema.no_info_plain_validator_function(
            self.validate,
            serialization=core_schema.plain_serializer_function_ser_schema(
                _tolist, return_schema=core_schema.list_schema()))

    def __get_pydantic_json_schema__(self, schema: core_schema.CoreSchema,
                                     handler: GetJsonSchemaHandler) -> JsonSchemaValue:
        out: dict[str, Any] = {"type": "number"}
        for _ in range(self.ndim or 1):
            out = {"type": "array", "items": out}
        return out


def _tolist(a: np.ndarray) -> Any:
    return np.asarray(a).tolist()


FloatArray = Annotated[np.ndarray, NDArraySpec()]
"""A float64 array of any shape (at least one dimension)."""
FloatVector = Annotated[np.ndarray, NDArraySpec(1)]
"""A float64 array of one dimension."""
FloatMatrix = Annotated[np.ndarray, NDArraySpec(2)]
"""A float64 array of two dimensions."""

Int = Annotated[int, PlainSerializer(int, return_type=int)]
"""An integer written as a Python int (also when the attribute holds a numpy integer)."""


def _number(value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"expected a number, got {value!r}")  # noqa: TRY004 (pydantic reports ValueError)
    return value


def _plain_number(value: Any) -> int | float:
    return int(value) if isinstance(value, (int, np.integer)) else float(value)


Number = Annotated[
    float, PlainValidator(_number, json_schema_input_type=float), PlainSerializer(_plain_number)
]
"""A number read and written as given, int or float (no conversion, no strings, no booleans):
for configurations whose own checks say which values are allowed."""


def _is_none(value: Any) -> bool:
    return value is None


OMIT_NONE = Field(exclude_if=_is_none)
"""Field metadata: the key is left out of the stored form when the value is None."""


@dataclass(frozen=True)
class Versioned:
    """Annotation metadata: the stored form carries ``"format": version`` as its first key.

    Reading refuses another version (or, unless ``missing_ok``, a form without one) with
    "the stored {what} has format X, this version reads format N{hint}".
    """

    version: int
    what: str
    hint: str = ""
    missing_ok: bool = False

    def __get_pydantic_core_schema__(self, source: Any, handler: GetCoreSchemaHandler
                                     ) -> core_schema.CoreSchema:
        inner = handler(source)

        def check(value: Any) -> Any:
            if not isinstance(value, Mapping):
                return value  # an instance, or a type error the inner schema reports
            got = value.get("format", self.version if self.missing_ok else None)
            if isinstance(got, bool) or got != self.version:
                raise PydanticCustomError(
                    "stored_format", "{message}",
                    {"message": f"the stored {self.what} has format {got!r}, this version reads "
                                f"format {self.version}{self.hint}"})
            return {k: v for k, v in value.items() if k != "format"}

        def dump(value: Any, nxt: core_schema.SerializerFunctionWrapHandler) -> Any:
            out = nxt(value)
            return {"format": self.version, **out} if isinstance(out, dict) else out

        return core_schema.no_info_before_validator_function(
            check, inner,
            serialization=core_schema.wrap_serializer_function_ser_schema(dump, schema=inner))

    def __get_pydantic_json_schema__(self, schema: core_schema.CoreSchema,
                                     handler: GetJsonSchemaHandler) -> JsonSchemaValue:
        out = handler(schema)
        try:
            target = handler.resolve_ref_schema(out)
        except LookupError:  # a definition still being generated: say it in words
            return {**out, "description": f'with "format": {self.version} as its first key'}
        target["properties"] = {"format": {"const": self.version, "type": "integer"},
                                **target.get("properties", {})}
        if not self.missing_ok:
            target["required"] = ["format", *target.get("required", [])]
        return out


def _describe(exc: ValidationError, what: str) -> str:
    """One line for the first error of ``exc``."""
    err = exc.errors(include_url=False)[0]
    loc = [str(p) for p in err["loc"]]
    kind = err["type"]
    if kind == "stored_format":
        return str(err["ctx"]["message"])
    where = f" in {'.'.join(loc[:-1])}" if len(loc) > 1 else ""
    if kind in ("unexpected_keyword_argument", "extra_forbidden") and loc:
        return f"{what}: unknown key {loc[-1]!r}{where}"
    if kind in ("missing_argument", "missing") and loc:
        return f"{what}: missing key {loc[-1]!r}{where}"
    msg = str(err["ctx"]["error"]) if kind == "value_error" and "ctx" in err else err["msg"]
    at = f" at {'.'.join(loc)}" if loc else ""
    return f"{what}: {msg}{at}"


class StoredForm(Generic[T]):
    """The stored JSON form of ``tp`` (a stored dataclass, or an ``Annotated`` one with
    :class:`Versioned`): ``dump`` gives JSON-ready Python data (dicts, lists, str, int, float,
    bool, None), ``load`` validates it back into objects.

    The ``TypeAdapter`` is built on first use, so importing a module costs nothing.
    """

    def __init__(self, tp: Any, what: str) -> None:
        self._tp = tp
        self.what = what

    @cached_property
    def adapter(self) -> TypeAdapter[T]:
        return TypeAdapter(self._tp)

    def dump(self, obj: T) -> dict[str, Any]:
        out = self.adapter.dump_python(obj, mode="json")
        if not isinstance(out, dict):
            raise TypeError(f"{self.what}: the stored form is not a JSON object")
        return out

    def load(self, data: Any) -> T:
        try:
            return self.adapter.validate_python(data)
        except ValidationError as exc:
            raise StoredFormatError(_describe(exc, self.what)) from None

    def json_schema(self) -> dict[str, Any]:
        return self.adapter.json_schema()
