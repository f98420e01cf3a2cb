"""Errors raised for user mistakes: one line naming where, what and what was expected."""

import os


class RocketflexError(Exception):
    """Base class of the errors the CLI prints as one line (no traceback)."""


class VehicleError(RocketflexError, ValueError):
    """A vehicle description is invalid.

    The message names the file (when known), the field path (``tanks[1].fill``), the value found and
    what was expected.
    """

    def __init__(self, path: str, value: object, expected: str, file: str | None = None):
        self.path = path
        self.value = value
        self.expected = expected
        self.file = file
        super().__init__(self._message())

    def _message(self) -> str:
        where = f"{self.file}: " if self.file else ""
        return f"{where}{self.path} = {_short(self.value)}: expected {self.expected}"

    def with_prefix(self, prefix: str) -> "VehicleError":
        """The same error with ``prefix`` put in front of its field path."""
        path = f"{prefix}.{self.path}" if self.path and not self.path.startswith("[") else prefix + self.path
        return VehicleError(path if self.path else prefix, self.value, self.expected, self.file)

    def in_file(self, file: str) -> "VehicleError":
        return VehicleError(self.path, self.value, self.expected, file)


class ArgumentError(RocketflexError, ValueError):
    """A function was called with an argument outside what it accepts (not a vehicle field).

    Parameters
    ----------
    argument : str
        The parameter's name in the function's signature (``"parameter"``, ``"values"``, ``"path"``), so that a
        caller can say it in its own terms: the CLI names the flag that fed the argument
        (``rocketflex.cli.OPTION_OF``).
    value : object
        The value received.
    expected : str
        What the argument accepts, as a phrase ("one of speed, time", "a file name ending in .mat or .npz").

    The message is ``argument 'ARGUMENT' = VALUE: expected EXPECTED``.
    """

    def __init__(self, argument: str, value: object, expected: str):
        self.argument = argument
        self.value = value
        self.expected = expected
        super().__init__(f"argument {argument!r} = {_short(value)}: expected {expected}")

    def named(self, name: str) -> str:
        """The message with the argument called ``name`` (e.g. the CLI flag ``--param``)."""
        return f"{name} = {_short(self.value)}: expected {self.expected}"


class AnalysisError(RocketflexError, RuntimeError):
    """An analysis could not be carried out (e.g. trim failed); the message says why."""


def _short(value: object) -> str:
    """The value as the message shows it: a file path whole (its end is what names the file), anything else
    (escaped by repr) cut to 80 characters."""
    if isinstance(value, os.PathLike):
        return repr(os.fspath(value))
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
