"""Typed exceptions: the library raises these for bad input; the CLI turns them into one line and exit 2."""


class MapvalError(Exception):
    """Base of every error that a user's input (file, parameter, message) can cause."""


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
    is both (``search radius must be ...``); a caller that knows the value by
    another name words it with :meth:`worded` (the command line: with its flag).
    """

    def __init__(self, parameter: str, requirement: str) -> None:
        self.parameter = parameter
        self.requirement = requirement
        super().__init__(self.worded(parameter.replace("_", " ")))

    def worded(self, name: str) -> str:
        """The message with ``name`` for the value, e.g. ``--search-radius must be in (0, 50] m, got 80``."""
        return f"{name} {self.requirement}"
