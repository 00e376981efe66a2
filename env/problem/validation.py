"""Validation of user mappings with messages that name the field and the reason."""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

__all__ = ["describe", "read_yaml", "validate_mapping"]

Model = TypeVar("Model", bound=BaseModel)


def describe(error: ValidationError, source: str) -> str:
    """``source: field 'a.b': reason`` for each error, one per line."""
    lines = []
    for item in error.errors():
        where = ".".join(str(p) for p in item["loc"]) or "(top level)"
        lines.append(f"{source}: field '{where}': {item['msg'].removeprefix('Value error, ')}")
    return "\n".join(lines)


def validate_mapping(model: type[Model], data: Any, source: str, error: type[Exception],
                     context: dict | None = None) -> Model:
    """``model`` from ``data``; raises ``error`` naming every bad field."""
    if not isinstance(data, dict):
        raise error(f"{source}: must be a mapping of fields, got {type(data).__name__}")
    try:
        return model.model_validate(data, context=context)
    except ValidationError as problem:
        raise error(describe(problem, source)) from None


def read_yaml(path: Path, error: type[Exception], source: str | None = None) -> Any:
    """The YAML document in ``path``; raises ``error`` naming ``source`` (default the file's name)."""
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as problem:
        raise error(f"{source or path.name}: not valid YAML: {problem}") from None
