import signal
import sys

# Guarded: worker processes started with "spawn" (macOS, Windows) import this module again.
if __name__ == "__main__":
    # Until the command installs its own handlers, a stop (during the imports, say) exits as a
    # stop does, with 130.
    for stop in (signal.SIGINT, signal.SIGTERM):
        signal.signal(stop, lambda *_: sys.exit(130))
    from .cli import main
    sys.exit(main())
