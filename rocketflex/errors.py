"""Errors raised for user mistakes: one line naming where, what and what was expected."""

import os


class RocketflexError(Exception):
    """Base class of the errors the CLI prints as one line (no traceback)."""


class VehicleError(RocketflexError, ValueError):
    """A vehicle description is invalid.

    The message names the file (when known), the field path (``tanks[1].fill``), the value found and
    what was expected: ``FILE: PATH = VALUE: expected EXPECTED``.

    Parameters
    ----------
    path : str
        Field path in the vehicle description (``"tanks[1].fill"``; empty for the whole file).
    value : object
        The value found.
    expected : str
        What the field accepts, as a phrase ("a number in (0, 1]").
    file : str or None, optional
        The vehicle file, when known (:func:`rocketflex.vehicle.io.load_vehicle` adds it).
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
        """The same error with ``prefix`` put in front of its field path.

        Parameters
        ----------
        prefix : str
            Field path of the enclosing table (``"tanks[1]"``).

        Returns
        -------
        VehicleError
            A new error at ``prefix.path`` (``prefix[i]`` for an index path), same value and expectation.
        """
        path = f"{prefix}.{self.path}" if self.path and not self.path.startswith("[") else prefix + self.path
        return VehicleError(path if self.path else prefix, self.value, self.expected, self.file)

    def in_file(self, file: str) -> "VehicleError":
        """The same error, named in ``file``.

        Parameters
        ----------
        file : str
            The vehicle file the error was found in.

        Returns
        -------
        VehicleError
            A new error with the same path, value and expectation, and ``file`` set.
        """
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

    Notes
    -----
    The message is ``argument 'ARGUMENT' = VALUE: expected EXPECTED``.
    """

    def __init__(self, argument: str, value: object, expected: str):
        self.argument = argument
        self.value = value
        self.expected = expected
        super().__init__(f"argument {argument!r} = {_short(value)}: expected {expected}")

    def named(self, name: str) -> str:
        """The message with the argument called ``name`` (e.g. the CLI flag ``--param``).

        Parameters
        ----------
        name : str
            What the caller calls the argument (a CLI flag, a file field).

        Returns
        -------
        str
            ``NAME = VALUE: expected EXPECTED``.
        """
        return f"{name} = {_short(self.value)}: expected {self.expected}"


class AnalysisError(RocketflexError, RuntimeError):
    """An analysis could not be carried out (e.g. trim failed); the message says why."""


def _short(value: object) -> str:
    """The value as the message shows it: a file path whole (its end is what names the file: a PathLike, or a
    string with a path separator), anything else (escaped by repr) cut to 80 characters."""
    if isinstance(value, os.PathLike):
        return repr(os.fspath(value))
    if isinstance(value, str) and os.sep in value and "\n" not in value and len(value) <= 4096:
        return repr(value)
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
