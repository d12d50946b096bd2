"""One way to load a room's YAML configuration into its pydantic model.

Every room keeps its parameters in one shipped YAML file, validated at load by a strict pydantic
model; a bad value is refused with a :class:`~forkpilot.errors.ConfigError` that names the file, the
key and the allowed range (read from the field's constraints, not only the one that failed).
"""

from __future__ import annotations

import typing
from importlib import resources
from pathlib import Path
from typing import Generic, TypeVar

import annotated_types as at
import yaml
from pydantic import BaseModel, ValidationError

from forkpilot.errors import ConfigError

M = TypeVar("M", bound=BaseModel)

_BOUNDS = ((at.Gt, "gt", ">"), (at.Ge, "ge", ">="), (at.Lt, "lt", "<"), (at.Le, "le", "<="))


def field_bounds(model: type[BaseModel], loc: tuple) -> str:
    """The allowed range of the field at ``loc`` as text ("> 0.1 and <= 10.0"), from its metadata."""
    cls: type[BaseModel] | None = model
    info = None
    for part in loc:
        if isinstance(part, int) or cls is None:
            continue
        info = cls.model_fields.get(str(part))
        if info is None:
            return ""
        cls = None
        for cand in (info.annotation, *typing.get_args(info.annotation)):
            if isinstance(cand, type) and issubclass(cand, BaseModel):
                cls = cand
    if info is None:
        return ""
    parts = [f"{sym} {getattr(m, attr)}" for m in info.metadata for typ, attr, sym in _BOUNDS if isinstance(m, typ)]
    return " and ".join(parts)


def format_validation_error(exc: ValidationError, source: str, model: type[BaseModel] | None = None) -> str:
    """``source: key: message (allowed: range), got value`` for the first error, and how many more."""
    errors = exc.errors()
    err = errors[0]
    loc = tuple(err["loc"])
    key = ".".join(str(p) for p in loc) or "(top level)"
    bounds = field_bounds(model, loc) if model is not None else ""
    if not bounds:
        ctx = err.get("ctx") or {}
        parts = [f"{sym} {ctx[attr]}" for _, attr, sym in _BOUNDS if attr in ctx]
        if "expected" in ctx:
            parts.append(f"one of {ctx['expected']}")
        bounds = " and ".join(parts)
    allowed = f" (allowed: {bounds})" if bounds else ""
    got = f", got {err['input']!r}" if "input" in err and not isinstance(err["input"], (dict, list, tuple)) else ""
    more = f" (+{len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{source}: {key}: {err['msg']}{allowed}{got}{more}"


def model_from_dict(model: type[M], data: object, source: str) -> M:
    """Validate ``data`` (a mapping) as ``model``; a bad value raises :class:`ConfigError`."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, source, model)) from None


def read_yaml(path: str | Path, what: str, hint: str = "") -> object:
    """Parse a YAML file; a missing or malformed file raises :class:`ConfigError` naming it."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{what} {p} not found" + (f" ({hint})" if hint else ""))
    try:
        return yaml.safe_load(p.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML ({str(exc).splitlines()[0]})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read {what} {p}: {exc}") from None


def load_model(model: type[M], path: str | Path, what: str, hint: str = "") -> M:
    """Read and validate a user's YAML file as ``model``."""
    return model_from_dict(model, read_yaml(path, what, hint), str(path))


def packaged_text(package: str, name: str) -> str:
    """The text of a YAML file shipped inside ``package``."""
    return resources.files(package).joinpath(name).read_text()


class ConfigLoader(Generic[M]):
    """The loaders of one room's configuration: the shipped file (``package``/``filename``, parsed once),
    a user's file, a mapping, and validated copies with some keys replaced."""

    def __init__(self, model: type[M], package: str, filename: str, what: str, hint: str = "", check=None):
        """``check(cfg, source)``: an extra consistency check after validation (raises ConfigError)."""
        self.model, self.package, self.filename, self.what, self.hint = model, package, filename, what, hint
        self.check = check
        self._default: M | None = None

    def from_dict(self, data: object, source: str | None = None) -> M:
        cfg = model_from_dict(self.model, data, source or self.what)
        if self.check is not None:
            self.check(cfg, source or self.what)
        return cfg

    def default_text(self) -> str:
        return packaged_text(self.package, self.filename)

    def default(self) -> M:
        if self._default is None:
            self._default = self.from_dict(yaml.safe_load(self.default_text()), self.filename)
        return self._default

    def load(self, path: str | Path | None = None) -> M:
        """The shipped configuration for ``None``, else the user's YAML file validated."""
        if path is None:
            return self.default()
        return self.from_dict(read_yaml(path, self.what, self.hint), str(path))

    def with_overrides(self, cfg: M, sections: dict[str, object]) -> M:
        """A copy of ``cfg`` with keys of some sections replaced (a whole section when the value is not
        a mapping), validated again like the file."""
        data = cfg.model_dump(mode="python")
        for section, values in sections.items():
            if section not in data:
                raise ConfigError(f"{self.what} has no section {section!r} (sections: {', '.join(data)})")
            if isinstance(data[section], dict) and isinstance(values, dict):
                data[section].update(values)
            else:
                data[section] = values
        return self.from_dict(data, f"{self.what} (overridden)")
