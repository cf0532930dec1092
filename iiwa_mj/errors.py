"""The package's exception types: one root, a few specific kinds."""

from __future__ import annotations


class IiwaMjError(Exception):
    """Root of every error this package raises on purpose.

    Every subclass pickles and unpickles to an equal error (same type, same
    message), so that errors cross process boundaries (a sweep's workers).
    """

    def __eq__(self, other: object) -> bool:
        return isinstance(other, IiwaMjError) and type(other) is type(self) and self.args == other.args

    def __hash__(self) -> int:
        return hash((type(self), self.args))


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

    def __reduce__(self) -> tuple[type[InvalidInputError], tuple[str, str]]:
        # Exception pickles its args (the joined message), which this
        # __init__ cannot take back: rebuild from the two parts instead, so
        # that a sweep's worker can send the error to its driver.
        return (type(self), (self.field, self.detail))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, InvalidInputError) or type(other) is not type(self):
            return False
        return (self.field, self.detail) == (other.field, other.detail)

    def __hash__(self) -> int:
        return hash((type(self), self.field, self.detail))


class SolverError(IiwaMjError):
    """The QP solver could not be set up or behaved outside its contract."""


class SimulationError(IiwaMjError):
    """The physics diverged or MuJoCo raised a warning that voids the run."""
