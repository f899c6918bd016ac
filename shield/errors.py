"""The one exception the shield raises for input it cannot check."""

from __future__ import annotations


class ShieldInputError(ValueError):
    """Input the shield cannot verify (NaN, inf, wrong type, inconsistent scene, ...).

    The shield fails closed: it raises this instead of returning any verdict.
    ``field`` names the offending field as a dotted path (``"lanes[1].tracks[0].v"``),
    ``row`` the batch row where the batch API found it (``None`` for the scalar API).
    """

    def __init__(self, field: str, message: str, row: int | None = None) -> None:
        self.field = field
        self.row = row
        where = f"row {row}: " if row is not None else ""
        super().__init__(f"{where}{field}: {message}")
