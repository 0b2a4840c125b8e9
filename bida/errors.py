"""The error types for bad input, shared by every layer."""

from __future__ import annotations

from enum import Enum
from typing import TypeVar

E = TypeVar("E", bound=Enum)


class InputError(ValueError):
    """Input a user gave is unusable (a config value, a checkpoint, a results file, an
    argument): every command line ends it with one line, ``error: <message>``, and exit 2."""


class ConfigError(InputError):
    """A configuration value is wrong; `key` is its dotted path (e.g. ``env.vehicles_count``)."""

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}")

    def under(self, prefix: str) -> ConfigError:
        """The same error with its key placed below `prefix` (``vehicles_count`` -> ``env.…``)."""
        return ConfigError(f"{prefix}.{self.key}", self.message)


def require(condition: bool, key: str, message: str) -> None:
    """Raise a :class:`ConfigError` for `key` unless `condition` holds."""
    if not condition:
        raise ConfigError(key, message)


def choice(kind: type[E], value: object, key: str) -> E:
    """`value` as a member of the enum `kind` (a config built in code is checked as a composed
    one is); a :class:`ConfigError` for `key` for any other value."""
    try:
        return kind(value)
    except ValueError:
        allowed = ", ".join(str(member) for member in kind)
        raise ConfigError(key, f"must be one of {allowed}, got {value!r}") from None
