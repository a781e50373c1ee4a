"""Exception hierarchy of bipedcli and the exit code each maps to.

Every error a user can cause or a job can meet is one of these classes; :func:`exit_code_for`
is the single table that turns exceptions into process exit codes (used by
:func:`bipedcli.cli.main.main`). Messages are one line and name the offending value and what
is allowed.

Exit codes
----------
0  success
1  the job itself failed (infeasible solve, a fall with ``--fail-on-fall``, ``verify`` found
   a bad entry)
2  usage or input error (unknown option value, unknown or ambiguous gait id, unreadable or
   unwritable path, malformed or too-new library)
3  internal error (a bug: please report it with the ``--debug`` traceback)
130 interrupted (Ctrl-C)
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_JOB_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130


class BipedError(Exception):
    """Base class of all anticipated bipedcli errors."""

    exit_code: int = EXIT_INTERNAL


class InputError(BipedError, ValueError):
    """Bad user input: an unknown name, an out-of-range value, a malformed file."""

    exit_code = EXIT_USAGE


class OutOfReachError(InputError):
    """A template gait whose start state the robot cannot reach (the decoder fails there):
    bad input for one run, a point's outcome in a search over gaits."""


class NotFoundError(InputError, KeyError):
    """A gait/run id, preset or file that does not exist."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class LibraryError(InputError):
    """The gait library cannot be used: not a library, newer schema, unwritable, corrupt."""


class NotStoredError(LibraryError):
    """A cached-only library (``Library.cached_only``) holds no entry for a key it was asked
    for; it computes nothing."""


class JobFailedError(BipedError):
    """The job ran but did not succeed: infeasible optimization, a fall, failed verification."""

    exit_code = EXIT_JOB_FAILED


def exit_code_for(exc: BaseException) -> int:
    """Return the process exit code for an exception (the one table of the project).

    Parameters
    ----------
    exc : BaseException
        The exception that ended the command.

    Returns
    -------
    int
        The exit code documented in this module's docstring and in the README.
    """
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    if isinstance(exc, BipedError):
        return exc.exit_code
    return EXIT_INTERNAL
