"""A base for the engine's frozen settings dataclasses: plain JSON-able dicts both ways."""

from __future__ import annotations

from dataclasses import asdict, fields


class Params:
    """Mixin for a frozen dataclass whose fields are numbers or flags with defaults."""

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict):
        """Known keys only, each converted to its default's type (JSON has no int/float split)."""
        defaults = cls()
        return cls(**{f.name: type(getattr(defaults, f.name))(d[f.name])
                      for f in fields(cls) if f.name in d})
