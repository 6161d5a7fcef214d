"""The one error type for bad dataset files."""


class DatasetError(ValueError):
    """A dataset file that cannot be used; the message names the file, the problem and the fix."""
