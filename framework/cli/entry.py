"""The ``hri`` console script: stop signals are handled before anything slow is imported.

Python turns Ctrl-C into ``KeyboardInterrupt`` from the moment the interpreter has started, but
:mod:`framework.cli.main` can handle it only once its own imports are done (tens of milliseconds,
more on a loaded machine): a Ctrl-C in between printed a traceback. This module imports nothing
that is not loaded already; until :mod:`framework.cli.main` is loaded, SIGINT or SIGTERM ends the
process at once with the one line and the exit code :func:`framework.cli.main.main` gives
(``interrupted``, 130 or 143: nothing has been written yet, so nothing needs cleaning up). Then
the default handlers come back and :func:`framework.cli.main.console` takes over.

What comes before this module (the interpreter's own start-up, ``site`` and the ``.pth`` files)
is Python's: a signal there ends the process as Python decides.
"""

from __future__ import annotations

import os
import sys

TYPE_CHECKING = False
if TYPE_CHECKING:
    import signal
else:  # the C module under `signal`, loaded with the interpreter: `import signal` takes milliseconds
    import _signal as signal

_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _stop_now(signum: int, frame: object) -> None:
    os.write(2, b"interrupted\n")
    os._exit(128 + signum)


def console() -> None:
    """The ``hri`` command (``[project.scripts]``): :func:`framework.cli.main.console`, with stop
    signals handled while it is imported. Signals someone else handles (e.g. ignored by
    ``nohup``) are left alone."""
    early = []
    for sig in _STOP_SIGNALS:
        previous = signal.getsignal(sig)
        if previous is signal.default_int_handler or previous == signal.SIG_DFL:
            signal.signal(sig, _stop_now)
            early.append((sig, previous))
    from framework.cli import main  # the slow import this module exists for

    try:
        for sig, previous in early:
            signal.signal(sig, previous)
        main.console()
    except KeyboardInterrupt:  # in the instant between the two handlers
        print("interrupted", file=sys.stderr)
        sys.exit(main.EXIT_INTERRUPTED)


if __name__ == "__main__":  # pragma: no cover
    console()
