"""The exit codes of `python -m creeper_addon` (docs/formats.md, Exit codes). No imports, so that
__main__ can use them before it knows that numpy is there."""

EXIT_OK = 0
"""done"""
EXIT_FAILED = 1
"""failed, not for the input's sake (out of memory, a worker died, say)"""
EXIT_BAD_INPUT = 2
"""bad input: a one-line message on stderr, never a traceback"""
EXIT_STOPPED = 130
"""stopped (Ctrl-C, SIGTERM, or the reader of stdout went away)"""
