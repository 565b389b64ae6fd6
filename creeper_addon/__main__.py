import signal
import sys


def _stopped(*_args):
    print("stopped", file=sys.stderr)
    sys.exit(130)


def run():
    """`python -m creeper_addon …`, and the `creeper` command pip installs (pyproject.toml)."""
    # Until the command installs its own handlers, a stop (during the imports, say) ends it as
    # any stop does.
    for stop in (signal.SIGINT, signal.SIGTERM):
        signal.signal(stop, _stopped)
    # A name or message the terminal's encoding cannot show is escaped, not a UnicodeEncodeError.
    sys.stdout.reconfigure(errors="backslashreplace")
    from .cli import main
    sys.exit(main())


# Guarded: worker processes started with "spawn" (macOS, Windows) import this module again.
if __name__ == "__main__":
    run()
