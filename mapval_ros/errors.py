"""Typed exceptions: the library raises these for bad input; the CLI turns them into one line and exit 2.

A :class:`Message` is worded as they are, for a warning that names parameters.
"""

from collections.abc import Mapping, Sequence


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

    def worded(self, names: Mapping[str, str]) -> str:
        """The message with the caller's ``names`` for the parameters it has them for, the library's for the rest."""
        return _worded(self.template, self.parameters, names)


class Message:
    """What is not an error but names parameters as a :class:`MapvalError` does (``"run again with {resume}"``,
    ``parameters=("resume",)``): a warning logged with it as its message says the library's names (``str()``);
    a handler that knows them by other names words it with :meth:`worded` (the command line: by its flags)."""

    def __init__(self, template: str, *, parameters: Sequence[str] = ()) -> None:
        self.template = template
        self.parameters = tuple(parameters)

    def worded(self, names: Mapping[str, str]) -> str:
        return _worded(self.template, self.parameters, names)

    def __str__(self) -> str:
        return self.worded({})


def _worded(template: str, parameters: Sequence[str], names: Mapping[str, str]) -> str:
    text = template
    for parameter in parameters:
        text = text.replace("{" + parameter + "}", names.get(parameter, parameter.replace("_", " ")))
    return text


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
