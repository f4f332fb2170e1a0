"""Errors a user can cause and fix.

Everything the library raises for bad input is an :class:`InputError` (a
``ValueError``), so the command line can print it as one line and exit 2, and a
caller can catch one type.
"""

__all__ = ["InputError", "FitError"]


class InputError(ValueError):
    """The input (a file, an argument) is not what the stage expects.

    The message names the value received and what was expected.
    """


class FitError(InputError):
    """The input was read but the rig could not be fitted to it (for example, a
    landmark could not be found). The message says which step failed and why."""
