"""The one exception the shield raises for input it cannot check."""

from __future__ import annotations


class ShieldInputError(ValueError):
    """Input the shield cannot verify (NaN, inf, wrong type, inconsistent scene, ...).

    The shield fails closed: it raises this instead of returning any verdict.
    ``field`` names the offending field as a dotted path (``"lanes[1].tracks[0].v"``),
    ``message`` says what is wrong with it, ``row`` is the batch row where the batch API found
    it (``None`` for the scalar API). ``str(exc)`` is ``"[row R: ]FIELD: MESSAGE"``.
    """

    def __init__(self, field: str, message: str, row: int | None = None) -> None:
        self.field = field
        self.message = message
        self.row = row
        where = f"row {row}: " if row is not None else ""
        super().__init__(f"{where}{field}: {message}")

    def at(self, prefix: str, old: str = "") -> ShieldInputError:
        """The same error with its field moved under ``prefix`` (replacing the leading
        ``old`` part of the path, e.g. ``"track"`` -> ``"lanes[1].tracks[0]"``)."""
        rest = self.field[len(old) :] if old and self.field.startswith(old) else "." + self.field
        return ShieldInputError(prefix + rest, self.message, self.row)

    def __reduce__(self) -> tuple[type, tuple[str, str, int | None]]:  # picklable across processes
        return (type(self), (self.field, self.message, self.row))
