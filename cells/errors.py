"""Errors of the cell library, in graphkit's exception family."""

from graphkit.errors import GraphkitError, InputError


class DataError(InputError):
    """A data file that cannot be read as what it claims to be; the message names the file."""


class DeviceError(GraphkitError):
    """A sensor driver or device that is not available; the message says what is missing."""
