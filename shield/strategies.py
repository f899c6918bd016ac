"""Alias of :mod:`shield.testing.strategies` (the Hypothesis strategies for scenes and
configs), kept so that ``from shield.strategies import scenes`` goes on working. Importing it
imports Hypothesis; ``import shield`` does not."""

from __future__ import annotations

from .testing.strategies import *  # noqa: F403
from .testing.strategies import __all__ as __all__
