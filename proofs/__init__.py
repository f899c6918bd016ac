"""Machine-checked proof obligations for every closed form and argument that shield/ relies on.

``python -m proofs`` discharges them all; see proofs/README.md for each obligation in plain
words, its assumptions and what is not covered.
"""

from __future__ import annotations

MODULES = ("ego", "stop", "leave", "others", "frontgap", "step", "tracker", "worlds", "monotone")


def load_all() -> None:
    """Import every obligation module (each registers its obligations on import)."""
    import importlib

    for m in MODULES:
        try:
            importlib.import_module(f"{__name__}.{m}")
        except ModuleNotFoundError as exc:  # pragma: no cover - while being written
            if exc.name != f"{__name__}.{m}":
                raise
