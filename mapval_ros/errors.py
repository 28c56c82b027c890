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
