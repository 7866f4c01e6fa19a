"""Errors that csfc reports to its users.

Every error a user can cause by what they wrote (a job file, a DXF, a CLI flag)
is an :class:`InputError`. The CLI prints it as one line,
``error: <file>: <field>: <reason>``, and exits with code 2. A result that fails
its verdict is an :class:`OutOfToleranceError` (exit code 3, every file still
written). Anything else that escapes is a bug in csfc and exits with code 1.
"""

from __future__ import annotations


class CsfcError(Exception):
    """Base class of every error csfc raises on purpose."""

    #: The exit code of the command that ends with this error.
    exit_code = 2


class InputError(CsfcError):
    """Invalid input: names the file, the field path and the reason.

    Parameters
    ----------
    reason : str
        Why the value is wrong, e.g. ``"must be > 0, got -3"``.
    source : str, optional
        The file (or other origin) the value came from, e.g. ``"job.toml"``.
    field : str, optional
        The dotted field path inside that file, e.g. ``"cutter.radius"``.

    Examples
    --------
    >>> str(InputError("must be > 0, got -3", source="job.toml", field="cutter.radius"))
    'job.toml: cutter.radius: must be > 0, got -3'
    """

    def __init__(self, reason: str, *, source: str | None = None, field: str | None = None):
        self.reason = reason
        self.source = source
        self.field = field
        super().__init__(self._format())

    def _format(self) -> str:
        parts = [p for p in (self.source, self.field) if p]
        parts.append(self.reason)
        return ": ".join(parts)

    def located(self, *, source: str | None = None, field: str | None = None) -> "InputError":
        """Return a copy that fills in the source and field where they are missing."""
        err = type(self)(
            self.reason,
            source=self.source or source,
            field=self.field or field,
        )
        err.__cause__ = self.__cause__
        return err


class NotAvailableError(InputError):
    """A stage or plugin the job asks for is not installed or not built yet."""


class PluginConflictError(CsfcError):
    """Two plugins registered the same kind and name."""


class OutOfToleranceError(CsfcError):
    """A verified result failed its verdict (scallop, uncut area, gouge, rapids, holes): exit code 3."""

    exit_code = 3


class PluginError(CsfcError):
    """A plugin declares something csfc does not know, e.g. a misspelt hook."""
