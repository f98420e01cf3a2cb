"""Progress bars on stderr (tqdm) for every step that can take more than a few seconds (docs/cli.md, "Progress").

When bars are shown (:func:`active`), in this order:

1. inside :func:`silenced` (the CLI's ``--json``): never;
2. a caller's explicit ``progress=True`` / ``False`` (``simulate``, ``sweep``, ...): as asked;
3. ``$ROCKETFLEX_PROGRESS``: ``1`` always, ``0`` never;
4. otherwise only when stderr is a terminal and this is not a worker process of a pool (a log file or a pipe gets
   no bar, and neither do the test suite, whose stderr is captured, nor the flights of ``--workers`` processes,
   whose progress the parent shows).

Bars nest: a step (one unit of work: a trim, a linearisation, a study; its elapsed time) shows only when it is the
outermost thing running; a loop (sweep points, flights, report sections) shows at the two outermost levels, the
inner one vanishing when done.
"""

from __future__ import annotations

import contextlib
import functools
import multiprocessing
import os
import sys
import threading
from collections.abc import Callable, Iterable, Iterator

from tqdm import tqdm

ENV = "ROCKETFLEX_PROGRESS"
#: loops are shown at nesting depths below this (0: the outermost)
MAX_DEPTH = 2

_silenced = 0
_depth = 0


def active(requested: bool | None = None) -> bool:
    """Whether a bar is shown (module docstring)."""
    if _silenced:
        return False
    if requested is not None:
        return bool(requested)
    env = os.environ.get(ENV, "").strip()
    if env in ("0", "1"):
        return env == "1"
    if multiprocessing.parent_process() is not None:
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


@contextlib.contextmanager
def silenced(on: bool = True) -> Iterator[None]:
    """No bar at all inside (``on=False``: no change); the CLI's ``--json``."""
    global _silenced
    _silenced += bool(on)
    try:
        yield
    finally:
        _silenced -= bool(on)


class _Bar(tqdm):
    """A tqdm bar that counts the nesting depth while it is open."""

    def __init__(self, *args, tick: bool = False, **kwargs):
        global _depth
        self._counted = not kwargs.get("disable", False)
        if self._counted:
            _depth += 1
        super().__init__(*args, **kwargs)
        self._stop = threading.Event()
        if tick and self._counted:       # redraw every second: the elapsed time moves between slow updates
            threading.Thread(target=_tick, args=(self, self._stop), daemon=True).start()

    def close(self):
        global _depth
        if getattr(self, "_counted", False):
            self._counted = False
            _depth -= 1
        if hasattr(self, "_stop"):
            self._stop.set()
        super().close()


def bar(iterable: Iterable | None = None, *, desc: str, total: int | None = None, unit: str = "it",
        progress: bool | None = None, tick: bool = False, **kwargs) -> tqdm:
    """A tqdm bar on stderr over a loop (``iterable`` or ``total`` updates); disabled per :func:`active` and
    beyond :data:`MAX_DEPTH` nested bars. ``tick``: redraw every second (for loops of slow items)."""
    show = active(progress) and _depth < MAX_DEPTH
    return _Bar(iterable, desc=desc, total=total, unit=unit, disable=not show, leave=_depth == 0, file=sys.stderr,
                dynamic_ncols=True, tick=tick, **kwargs)


@contextlib.contextmanager
def step(desc: str, progress: bool | None = None) -> Iterator[None]:
    """One unit of work (a trim, a linearisation): a bar of one item with its elapsed time, shown only when
    nothing else is (depth 0)."""
    show = active(progress) and _depth == 0
    with _Bar(total=1, desc=desc, unit="step", disable=not show, leave=True, file=sys.stderr,
              bar_format="{desc}: {elapsed}", dynamic_ncols=True, tick=True) as b:
        yield
        b.update(1)


def _tick(b: tqdm, stop: threading.Event) -> None:
    while not stop.wait(1.0):
        b.refresh()


def timed(describe: Callable[..., str]):
    """Decorator: run the function inside :func:`step`, described by ``describe(*args, **kwargs)``."""
    def decorate(fn):
        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            try:
                desc = describe(*args, **kwargs)
            except Exception:          # odd arguments: the function itself says what is wrong with them
                desc = fn.__name__
            with step(desc):
                return fn(*args, **kwargs)
        return wrapper
    return decorate
