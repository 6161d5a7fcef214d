"""The error types for bad dataset files and for asking a dataset for what it lacks."""

from imureach.errors import ImureachError, InputError


class DatasetError(ImureachError, ValueError):
    """A dataset file that cannot be used; the message names the file, the problem and the fix."""


class NoTorsoBandError(InputError):
    """The torso band's columns were asked of a dataset recorded without that band."""
