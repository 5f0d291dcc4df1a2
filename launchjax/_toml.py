"""Typed, range-checked access to parsed TOML tables, shared by the config readers.

Every error names the key path, the value and what is allowed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math

import numpy as np

__all__ = ["ScenarioError", "Table"]


class ScenarioError(ValueError):
    """An invalid scenario file: names the key, the value and what is allowed."""


class Table:
    """A TOML table that hands out typed, range-checked values and rejects unknown keys."""

    def __init__(self, data: dict, path: str):
        if not isinstance(data, dict):
            raise ScenarioError(f"[{path}] must be a table, got {data!r}")
        self.data, self.path, self.used = data, path, set()

    def _key(self, key):
        return f"{self.path}.{key}" if self.path else key

    def get(self, key, default=dataclasses.MISSING, *, lo=-math.inf, hi=math.inf, strict_lo=False):
        self.used.add(key)
        if key not in self.data:
            if default is dataclasses.MISSING:
                raise ScenarioError(f"{self._key(key)} is required")
            return default
        value = self.data[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ScenarioError(f"{self._key(key)} must be a number, got {value!r}")
        ok = (value > lo if strict_lo else value >= lo) and value <= hi
        if not ok or not math.isfinite(value):
            bound = f"> {lo}" if strict_lo else f">= {lo}"
            raise ScenarioError(f"{self._key(key)} = {value!r} must be {bound} and <= {hi}")
        return float(value)

    def integer(self, key, default=dataclasses.MISSING, *, lo=-math.inf, hi=math.inf) -> int:
        """A whole number (a count, a seed): 2.5 is refused, not truncated; 3.0 is 3."""
        value = self.get(key, default, lo=lo, hi=hi)
        if value != int(value):
            raise ScenarioError(f"{self._key(key)} = {self.data[key]!r} must be a whole number")
        return int(value)

    def vector(self, key, shape, default=dataclasses.MISSING, *, lo=-math.inf, hi=math.inf):
        """An array of `shape` (None: any length), finite, every entry within [lo, hi]."""
        self.used.add(key)
        if key not in self.data:
            if default is dataclasses.MISSING:
                raise ScenarioError(f"{self._key(key)} is required")
            return np.asarray(default, dtype=float)
        try:
            value = np.asarray(self.data[key], dtype=float)
        except (TypeError, ValueError) as err:
            msg = f"{self._key(key)} must be numbers, got {self.data[key]!r}"
            raise ScenarioError(msg) from err
        if any(want is not None and got != want for got, want in zip(value.shape, shape)) or (
            value.ndim != len(shape)
        ):
            want = "x".join("n" if d is None else str(d) for d in shape)
            raise ScenarioError(
                f"{self._key(key)} must be a {want} array, got {self.data[key]!r} "
                f"(shape {value.shape})"
            )
        if not np.all(np.isfinite(value)):
            raise ScenarioError(f"{self._key(key)} must be finite, got {value.tolist()}")
        if not np.all((value >= lo) & (value <= hi)):
            unit = " deg" if key.endswith("_deg") else ""  # (the one unit given as a word)
            raise ScenarioError(
                f"{self._key(key)} = {value.tolist()} must be within [{lo:g}, {hi:g}]{unit}"
            )
        return value

    def choice(self, key, allowed, default=dataclasses.MISSING):
        self.used.add(key)
        if key not in self.data:
            if default is dataclasses.MISSING:
                raise ScenarioError(f"{self._key(key)} is required (one of {sorted(allowed)})")
            return default
        value = self.data[key]
        # (A list or table is no choice: `in` would raise TypeError for it on a set. And 1
        # is not true: `1 in {True, False}` holds, so the type must be an allowed one too.)
        same_type = any(type(value) is type(a) for a in allowed)
        if isinstance(value, list | dict) or not same_type or value not in allowed:
            raise ScenarioError(f"{self._key(key)} = {value!r} must be one of {sorted(allowed)}")
        return value

    def text(self, key, default=""):
        self.used.add(key)
        value = self.data.get(key, default)
        if not isinstance(value, str):
            raise ScenarioError(f"{self._key(key)} must be a string, got {value!r}")
        return value

    def table(self, key):
        self.used.add(key)
        return Table(self.data.get(key, {}), self._key(key))

    def tables(self, key):
        self.used.add(key)
        items = self.data.get(key, [])
        if not isinstance(items, list):
            raise ScenarioError(f"{self._key(key)} must be an array of tables ([[{key}]])")
        return [Table(item, f"{self._key(key)}[{i}]") for i, item in enumerate(items)]

    @contextlib.contextmanager
    def naming(self):
        """Within it, a ValueError (a model's own check, e.g. knots not increasing) becomes a
        ScenarioError that names this table's key path."""
        try:
            yield
        except ScenarioError:
            raise
        except ValueError as err:
            raise ScenarioError(f"{self.path}: {err}") from err

    def done(self):
        unknown = set(self.data) - self.used
        if unknown:
            given = ", ".join(f"{self._key(k)} = {self.data[k]!r}" for k in sorted(unknown))
            raise ScenarioError(
                f"unknown key(s) {given} in [{self.path or 'top level'}]; "
                f"allowed: {sorted(self.used)}"
            )
