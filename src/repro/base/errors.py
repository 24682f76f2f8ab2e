"""The one exception type for bad input.

Every check on user input raises :class:`ReproError` with a one-line message that says what is
wrong and how to fix it; the CLI prints it and exits with code 2.
"""


class ReproError(ValueError):
    """Bad input. ``str(err)`` is a single line: what is wrong, and how to fix it."""


def one_line(text) -> str:
    """``text`` on one line: line breaks (and runs of blanks around them) become single spaces.

    Messages that quote other libraries (torch, numpy, the OS) can span lines; the command lines
    print every error through this so that stderr gets exactly one line."""
    return " ".join(str(text).split())


def error_line(prog: str, err: BaseException) -> str:
    """The one line a command prints for ``err``: ``PROG: error: MESSAGE``.

    An :class:`OSError` (a disk full, a folder that cannot be written) names its file and the
    system's reason instead of its repr."""
    if isinstance(err, OSError) and not isinstance(err, ReproError):
        what = err.strerror or type(err).__name__
        where = f" {str(err.filename)!r}" if err.filename is not None else ""
        msg = f"cannot access{where}: {what}"
    elif isinstance(err, MemoryError):
        msg = f"out of memory ({err})" if str(err) else "out of memory"
    else:
        msg = str(err) or type(err).__name__
    return f"{prog}: error: {one_line(msg)}"


class ReproWarning(UserWarning):
    """Something the user should know (a default applied, input repaired, a likely mistake); the
    command line prints each as one ``repro: warning: ...`` line."""
