"""Typed exceptions: the library raises these for bad input; the CLI turns them into one line and exit 2. A warning
that names parameters as they do is :class:`Worded`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any


class MapvalError(Exception):
    """Base of every error that a user's input (file, parameter, message) can cause.

    A message that names the parameters which would set it right names each by the library's
    name in braces, listed in ``parameters`` (``"... exist; use {force} to overwrite"``,
    ``parameters=("force",)``): ``str()`` says ``force`` (``search_radius`` as ``search radius``);
    a caller that knows them by other names words the message with :meth:`worded` (the command
    line: ``use --force to overwrite``).
    """

    def __init__(self, message: str = "", *, parameters: Sequence[str] = ()) -> None:
        self.template = message
        self.parameters = tuple(parameters)
        super().__init__(self.worded({}))

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle the error whole, so that it crosses a process pool (a study's or ``validate --bag``'s workers).

        Exception's own pickling makes the error again as ``type(self)(*self.args)``, the worded message its one
        argument, which ``ParameterError`` (two arguments) refuses with a TypeError. The error is made again
        without ``__init__`` instead, then given its arguments and attributes as they were.
        """
        return _restored, (type(self), self.args), self.__dict__

    def worded(self, names: Mapping[str, str]) -> str:
        """The message with the caller's ``names`` for the parameters it has them for, the library's for the rest."""
        return _word(self.template, self.parameters, names)


class Worded(str):
    """A warning's text that names parameters as a :class:`MapvalError` does (``{force}``, in ``parameters``).

    It is the library's wording as a ``str`` (``force``), so any caller can print it; one that knows
    the parameters by other names words it with :meth:`worded` (the command line: ``--force``)."""

    template: str
    parameters: tuple[str, ...]

    def __new__(cls, template: str, parameters: Sequence[str]) -> Worded:
        text = super().__new__(cls, _word(template, tuple(parameters), {}))
        text.template, text.parameters = template, tuple(parameters)
        return text

    @classmethod
    def of(cls, error: MapvalError) -> Worded:
        """An error's message as a text that keeps its parameters (a frame's reason to be skipped, say)."""
        return cls(error.template, error.parameters)

    def worded(self, names: Mapping[str, str]) -> str:
        """The text with the caller's ``names`` for the parameters it has them for, the library's for the rest."""
        return _word(self.template, self.parameters, names)


def _word(template: str, parameters: tuple[str, ...], names: Mapping[str, str]) -> str:
    for parameter in parameters:
        template = template.replace("{" + parameter + "}", names.get(parameter, parameter.replace("_", " ")))
    return template


def first_of(texts: Sequence[str], shown: int) -> str:
    """The first ``shown`` of ``texts`` joined by "; ", and how many more: a message names a few of many problems."""
    more = len(texts) - shown
    return "; ".join(texts[:shown]) + (f"; and {more} more" if more > 0 else "")


def _restored(kind: type[MapvalError], args: tuple[Any, ...]) -> MapvalError:
    """A :class:`MapvalError` of ``kind`` with ``args``, its attributes to be set by unpickling."""
    error = kind.__new__(kind)
    error.args = args
    return error


class MapError(MapvalError):
    """A map file or road index that cannot be read, or holds no usable roads."""


class CalibrationError(MapvalError):
    """A camera calibration that is missing fields or cannot describe a real camera."""


class DatasetError(MapvalError):
    """A dataset layout or file that does not follow the Cityscapes conventions."""


class ConfigError(MapvalError):
    """A configuration value that is out of range or of the wrong kind."""


class ParameterError(ConfigError):
    """A value the library was given that it cannot use, said in the library's terms.

    ``parameter`` is the library's name for the value (``"search_radius"``),
    ``requirement`` what it must be (``"must be in (0, 50] m, got 80"``). The message
    is both (``search radius must be ...``); the command line words it with the
    flag (``--search-radius must be ...``), as any message that names parameters.
    """

    def __init__(self, parameter: str, requirement: str) -> None:
        self.parameter = parameter
        self.requirement = requirement
        super().__init__("{" + parameter + "} " + requirement, parameters=(parameter,))
