"""Shared helpers for the per-category parameter dataclasses (validation, sampling)."""

from __future__ import annotations

import numpy as np

from warp.errors import WarpError


def check(ok: bool, category: str, message: str) -> None:
    """Raise a one-line WarpError for an invalid parameter combination."""
    if not ok:
        raise WarpError(f"procedural {category}: {message}")


def positive(category: str, **values: float) -> None:
    """Every named value must be finite and > 0."""
    for name, value in values.items():
        check(bool(np.isfinite(value)) and value > 0, category, f"{name} must be > 0, got {value}")


def uniform(rng: np.random.Generator, lo: float, hi: float) -> float:
    """A python float drawn uniformly from [lo, hi) (keeps dataclass fields plain floats)."""
    return float(rng.uniform(lo, hi))
