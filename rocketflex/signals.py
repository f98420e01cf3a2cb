"""Stopping when asked: Ctrl-C (SIGINT) and SIGTERM end a command promptly, with its partial results kept and
marked, and every process it started ended (docs/cli.md, "Interrupts and exit codes").

CasADi catches an interrupt that arrives during one of its calls (an IDAS integration, a solve) and raises a
``RuntimeError`` in its place, which a caller cannot tell from a numerical failure. :func:`interruptible` installs
handlers that first record the signal and then raise :class:`Interrupted` (a ``KeyboardInterrupt``), so that a
caller catching CasADi's ``RuntimeError`` asks :func:`pending` whether it was an interrupt and raises
:class:`Interrupted` again (:func:`reraise_if_interrupted`). SIGTERM is handled like SIGINT, so that ``finally``
blocks run (worker processes ended, output folders marked) instead of the process dying where it stands.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

#: the signals handled, and the shell's exit status of a command they end (128 + the signal's number)
HANDLED = (signal.SIGINT, signal.SIGTERM)

_received: list[int] = []


class Interrupted(KeyboardInterrupt):
    """The run was stopped by a signal (``signum``: SIGINT for Ctrl-C, SIGTERM)."""

    def __init__(self, signum: int = signal.SIGINT):
        self.signum = int(signum)
        super().__init__(signal_name(self.signum))

    def __reduce__(self):
        return type(self), (self.signum,)

    @property
    def exit_status(self) -> int:
        """The command's exit status: 128 + the signal's number (130 for Ctrl-C, 143 for SIGTERM)."""
        return 128 + self.signum


def signal_name(signum: int) -> str:
    """``"SIGINT"``, ``"SIGTERM"``, ..."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def _handler(signum, frame) -> None:
    _received.append(int(signum))
    raise Interrupted(signum)


def pending() -> int | None:
    """The last signal received under :func:`interruptible` (None if none was)."""
    return _received[-1] if _received else None


def clear() -> None:
    """Forget the signals received (a new run starts)."""
    _received.clear()


def reraise_if_interrupted(err: BaseException | None = None) -> None:
    """Raise :class:`Interrupted` if a signal arrived (``err``, e.g. CasADi's RuntimeError, is chained)."""
    signum = pending()
    if signum is not None:
        raise Interrupted(signum) from err


def interrupt_signal(err: BaseException) -> int | None:
    """The signal that ``err`` stands for: its own (an :class:`Interrupted`), SIGINT for a plain
    ``KeyboardInterrupt``, the pending one for another error raised after a signal arrived (CasADi's), else None."""
    if isinstance(err, Interrupted):
        return err.signum
    if isinstance(err, KeyboardInterrupt):
        return int(signal.SIGINT)
    return pending()


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """Handle SIGINT and SIGTERM as :class:`Interrupted` inside the block (main thread only; elsewhere Python
    delivers no signal and the block runs as it is). The previous handlers come back when it ends; a block inside
    another keeps the signals the outer one recorded."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    outer = [signal.getsignal(s) for s in HANDLED]
    nested = outer[0] is _handler
    if not nested:
        clear()
    for s in HANDLED:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, h in zip(HANDLED, outer, strict=True):
            signal.signal(s, h if h is not None else signal.SIG_DFL)
