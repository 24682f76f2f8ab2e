"""The one exception type for bad input.

Every check on user input raises :class:`ReproError` with a one-line message that says what is
wrong and how to fix it; the CLI prints it and exits with code 2.
"""


class ReproError(ValueError):
    """Bad input. ``str(err)`` is a single line: what is wrong, and how to fix it."""
