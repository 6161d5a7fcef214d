"""The project's error family (as scikit-learn's ``sklearn/exceptions.py``).

Every error that imureach raises for bad input, a bad file or an unusable environment derives
from :class:`ImureachError`; its message names the problem and the fix. The ``imureach`` command
prints these (and operating-system errors, with their path) as one ``imureach: error: ...`` line,
and leaves a traceback only for real bugs. Each also derives from the built-in type a caller
would expect (``ValueError`` for bad values), so ``except ValueError`` keeps working.
"""

from __future__ import annotations


class ImureachError(Exception):
    """Base of the project's own errors: the message names the problem and the fix."""


class InputError(ImureachError, ValueError):
    """A value, option or file content that cannot be used (a bad flag, a malformed file)."""
