"""How a ``lanner`` command is stopped: Ctrl-C (SIGINT) and SIGTERM end it the same clean way.

:func:`install` makes both raise :class:`Interrupted` in the main thread, a
``KeyboardInterrupt``, so that every ``finally`` runs and ``lanner run`` keeps every record it
has (``docs/run.md``). Work that a signal must not cut in two — one record line, a rename — runs
inside :func:`deferred`: a signal that arrives there raises as the block ends. The exit code is
128 + the signal's number: 130 for SIGINT, 143 for SIGTERM.
"""

import contextlib
import signal

__all__ = ["Interrupted", "install", "deferred"]


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived.

    Members
    -------
    signum : int
    exit_code : int
        128 + ``signum``.
    name : str
        "SIGINT" or "SIGTERM".
    """

    def __init__(self, signum=signal.SIGINT):
        super().__init__(signum)
        self.signum = signum
        self.exit_code = 128 + signum
        self.name = signal.Signals(signum).name


_deferring = 0
_pending = None


def _handler(signum, frame):
    global _pending
    if _deferring:
        _pending = signum
        return
    raise Interrupted(signum)


def install():
    """SIGINT and SIGTERM raise :class:`Interrupted` (call from the main thread)."""
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, _handler)


@contextlib.contextmanager
def deferred():
    """A block no signal cuts in two: one arriving inside it raises as the block ends (or, when
    the block raises, at the end of the next one)."""
    global _deferring, _pending
    _deferring += 1
    try:
        yield
    finally:
        _deferring -= 1
    if not _deferring and _pending is not None:
        signum, _pending = _pending, None
        raise Interrupted(signum)
