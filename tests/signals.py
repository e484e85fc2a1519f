"""Signal dispositions for the tests that interrupt a child process or watch the handlers.

A shell without job control starts a background job (`pytest ... &`, some CI runners) with SIGINT ignored, and every
child inherits that; Python then installs no KeyboardInterrupt handler, and flexdrake rightly leaves an ignored
Ctrl-C ignored. These helpers give the tests the disposition of a process started from a terminal, so that they
test Ctrl-C whatever launched the suite.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator


def ctrl_c_as_from_a_terminal() -> None:
    """`preexec_fn` for a child process: SIGINT back to its default action, so that the child's Python installs its
    KeyboardInterrupt handler (as in a process started from a terminal)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@contextlib.contextmanager
def python_default_ctrl_c() -> Iterator[None]:
    """For the block, this process's SIGINT handler is Python's default (`signal.default_int_handler`); the previous
    one is restored after it."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
