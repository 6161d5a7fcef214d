"""The one error type for bad dataset files."""

from imureach.errors import ImureachError


class DatasetError(ImureachError, ValueError):
    """A dataset file that cannot be used; the message names the file, the problem and the fix."""
