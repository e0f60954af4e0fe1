"""Encoding of messages on the wire and in logs: JSON bytes, JSON Schema per model."""

from __future__ import annotations

import json
from functools import cache
from typing import TypeVar

from pydantic import ValidationError

from protocol.messages import Message

__all__ = ["DecodeError", "decode", "encode", "schema_bytes", "schema_name"]

M = TypeVar("M", bound=Message)


class DecodeError(ValueError):
    """A payload is not valid JSON of the expected model (garbage, wrong schema, NaN…)."""

    @classmethod
    def of(cls, model: type[Message], exc: ValidationError) -> DecodeError:
        """The error for ``exc``, naming the model, where it failed (first error) and why."""
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first.get("loc", ())) or "<root>"
        return cls(f"invalid {model.__name__}: {where}: {first.get('msg')}")


def encode(msg: Message) -> bytes:
    """The JSON bytes of ``msg`` (pydantic-core serialises straight to bytes, no str detour)."""
    return msg.__pydantic_serializer__.to_json(msg)


def decode(model: type[M], payload: bytes | bytearray) -> M:
    """Validate ``payload`` as ``model``; raise :class:`DecodeError` naming the problem."""
    try:
        # The validator itself: model_validate_json only forwards to it, a call frame later.
        msg: M = model.__pydantic_validator__.validate_json(payload)
    except ValidationError as exc:
        raise DecodeError.of(model, exc) from None
    return msg


def schema_name(model: type[Message]) -> str:
    """The MCAP schema name of ``model``: its class name (fixed by DESIGN.md §3)."""
    return model.__name__


@cache
def schema_bytes(model: type[Message]) -> bytes:
    """The JSON Schema of ``model`` as bytes, the ``jsonschema`` MCAP schema data."""
    return json.dumps(model.model_json_schema(), sort_keys=True).encode()
