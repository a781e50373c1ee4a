"""Console-script entry point (``bipedcli``).

Exceptions inside a command are mapped to exit codes by
:class:`bipedcli.cli.app.BipedGroup` with :func:`bipedcli.errors.exit_code_for`. This entry
point adds what can happen outside a command: Ctrl-C while the CLI is being imported or the
arguments parsed (exit 130, as inside a command), and a closed stdout pipe
(``bipedcli library export ID --format csv | head``), which ends the output quietly.
"""

from __future__ import annotations

import os
import sys

from bipedcli.errors import EXIT_INTERRUPTED


def main(argv: list[str] | None = None) -> int:
    """Run the CLI and return its exit code.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; defaults to ``sys.argv[1:]``.
    """
    try:
        from bipedcli.cli.app import app

        app(args=argv, prog_name="bipedcli", standalone_mode=True)
    except SystemExit as exc:
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    except KeyboardInterrupt:
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)  # exiting: a second Ctrl-C changes nothing
        sys.stderr.write("interrupted\n")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        _silence_stdout()
        return 0
    finally:
        try:
            sys.stdout.flush()
        except BrokenPipeError:  # the reader went away after the last write
            _silence_stdout()
    return 0


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush does not fail again."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
