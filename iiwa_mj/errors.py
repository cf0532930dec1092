"""The package's exception types: one root, a few specific kinds."""

from __future__ import annotations


class IiwaMjError(Exception):
    """Root of every error this package raises on purpose."""


class InvalidInputError(IiwaMjError, ValueError):
    """A user-supplied value is malformed or out of its accepted range.

    The message reads ``"<field>: <detail>"``; the detail says what was wrong
    and what is accepted, so that a front end (the CLI) can put its own name
    for the field (its flag) in front of it.

    Attributes:
        field: Name of the offending input, as the library spells it
            (``RunConfig``'s attribute, a function's argument).
        detail: What was wrong and the accepted values, without the field.
    """

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.detail = message


class SolverError(IiwaMjError):
    """The QP solver could not be set up or behaved outside its contract."""


class SimulationError(IiwaMjError):
    """The physics diverged or MuJoCo raised a warning that voids the run."""
