import signal
import sys

from .exit_codes import EXIT_BAD_INPUT, EXIT_STOPPED


def _stopped(*_args):
    print("stopped", file=sys.stderr)
    sys.exit(EXIT_STOPPED)


# Guarded: worker processes started with "spawn" (macOS, Windows) import this module again.
if __name__ == "__main__":
    # Until the command installs its own handlers, a stop (during the imports, say) ends it as
    # any stop does.
    for stop in (signal.SIGINT, signal.SIGTERM):
        signal.signal(stop, _stopped)
    # A name or message the terminal's encoding cannot show is escaped, not a UnicodeEncodeError.
    sys.stdout.reconfigure(errors="backslashreplace")
    try:
        import numpy  # noqa: F401  (the engine's one dependency: a line, not a traceback)
    except ImportError:
        print("error: numpy is not installed (pip install numpy)", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    from .cli import main
    sys.exit(main())
