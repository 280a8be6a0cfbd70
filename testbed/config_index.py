"""Every key of the configuration tree with its type, default and description, walked from
the pydantic models (`testbed config [PREFIX]`, and the did-you-mean of unknown keys)."""
from __future__ import annotations

import typing
from dataclasses import dataclass
from typing import Any

from pydantic.fields import FieldInfo

from testbed.settings_base import Section


@dataclass(frozen=True)
class Key:
    path: str            # dotted, e.g. noise.scale
    type: str            # e.g. float >= 0, Literal['a', 'b'], list[Box]
    default: Any
    description: str


_BOUNDS = {"ge": ">=", "gt": ">", "le": "<=", "lt": "<"}


def _type_name(ann: Any) -> str:
    if isinstance(ann, type) and not typing.get_args(ann):
        return ann.__name__
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if origin is typing.Literal:
        return " | ".join(repr(a) for a in args)
    if origin is not None and args:
        name = getattr(origin, "__name__", str(origin))
        return f"{name}[{', '.join('None' if a is type(None) else _type_name(a) for a in args)}]"
    return str(ann).replace("typing.", "")


def _type(field: FieldInfo) -> str:
    bounds = [f"{op} {getattr(m, attr)}" for m in field.metadata for attr, op in _BOUNDS.items()
              if getattr(m, attr, None) is not None]
    return " ".join([_type_name(field.annotation), *bounds])


def _default(field: FieldInfo) -> Any:
    value = field.get_default(call_default_factory=True)
    if isinstance(value, Section):
        return value.model_dump(mode="json")
    if isinstance(value, list):
        return [v.model_dump(mode="json") if isinstance(v, Section) else v for v in value]
    return value


def section_of(field: FieldInfo):
    ann = field.annotation
    return ann if isinstance(ann, type) and issubclass(ann, Section) else None


def keys(model: type[Section], prefix: str = "") -> list[Key]:
    """Every leaf key below model (testbed.config.Config: the whole tree), in declaration order."""
    out = []
    for name, field in model.model_fields.items():
        path = f"{prefix}{name}"
        sub = section_of(field)
        if sub is not None:
            out += keys(sub, f"{path}.")
        else:
            out.append(Key(path, _type(field), _default(field), field.description or ""))
    return out


def matching(model: type[Section], prefix: str) -> list[Key]:
    """The keys of model at or below a dotted prefix (noise, noise.scale); [] when it names nothing."""
    prefix = prefix.strip(".")
    return [k for k in keys(model) if not prefix or k.path == prefix or k.path.startswith(prefix + ".")]
