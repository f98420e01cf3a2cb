"""Writing files so that a reader never sees half of one, nor a folder that mixes two runs (docs/cli.md, "Output
folders").

* :func:`atomic_path` (and :func:`write_text`, :func:`write_json`, :func:`savefig`): the file is written under a
  temporary name in the same folder, then renamed over the target (``os.replace``, atomic on one file system): a
  reader sees the old file or the new one, never a truncated one; a temporary left by a killed process is hidden
  (``.NAME.tmp-*``) and removed by the next :class:`ResultFolder` on that folder.
* :class:`ResultFolder`: a folder of results written by one run. While it is written it holds a marker file
  ``INCOMPLETE`` (what is writing it, and, if the run ended early, why); the files of the older run that wrote
  the folder (its manifest ``.rocketflex-files``) are removed first; a lock on the folder keeps two runs from
  writing into it at once (the second waits, or, with ``wait=False``, is refused). A folder without ``INCOMPLETE``
  is the complete output of one run. Sub-folders named in ``keep`` (``dispersion --out``'s ``rows/``, the store a
  rerun resumes from) are not outputs: never listed in the manifest, never removed as an older run's.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import time
from collections.abc import Iterator
from pathlib import Path

from rocketflex.errors import RocketflexError

try:
    import fcntl
except ImportError:          # pragma: no cover - Windows: no advisory lock, the marker and the renames remain
    fcntl = None

#: marker file of a folder being written, or left by a run that ended before it was complete
INCOMPLETE = "INCOMPLETE"
#: the files a run wrote into a result folder (relative paths, JSON), removed by the next run into that folder
MANIFEST = ".rocketflex-files"
LOCK = ".rocketflex-lock"
_TMP_TAG = ".tmp-"


def _temporary(path: Path) -> Path:
    """A new hidden name beside ``path`` with the same suffix (numpy and matplotlib choose the format by it)."""
    return path.with_name(f".{path.stem}{_TMP_TAG}{os.getpid()}-{secrets.token_hex(4)}{path.suffix}")


@contextlib.contextmanager
def atomic_path(path) -> Iterator[Path]:
    """A temporary path to write ``path`` through: renamed onto ``path`` when the block ends normally, removed
    when it raises (an interrupt included).

    Parameters
    ----------
    path : str or Path
        The file to write (its folder must exist).

    Yields
    ------
    Path
        Where to write (same folder and suffix as ``path``).
    """
    path = Path(path)
    tmp = _temporary(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_text(path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_path`); the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_json(path, obj, **kwargs) -> Path:
    """Write ``obj`` as strict JSON (no NaN or infinity: ``allow_nan=False``, a ValueError otherwise), indented,
    to ``path`` atomically; the path."""
    return write_text(path, json.dumps(obj, indent=2, allow_nan=False, **kwargs) + "\n")


def savefig(fig, path, **kwargs) -> Path:
    """``fig.savefig`` to ``path`` atomically (the format from its suffix); the path."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, **kwargs)
    return Path(path)


class ResultFolder:
    """A context manager for writing one run's results into a folder (module docstring).

    Parameters
    ----------
    folder : str or Path
        The folder (created with its parents if missing).
    what : str
        What writes it (``"rocketflex simulate"``), said in the ``INCOMPLETE`` marker.
    outputs : sequence of str
        The names this run writes at the top of the folder, removed at the start when no manifest says what the
        older run wrote (a folder of an older rocketflex), so that no file of another run stays beside the new
        ones.
    wait : bool
        Whether to wait for another run writing the folder (True), or refuse at once (a RocketflexError).
    keep : sequence of str
        Sub-folders (relative paths) whose files outlive the run: left out of the manifest and never removed as
        stale, even when an older manifest lists them (only the hidden temporaries of a killed process are).

    Notes
    -----
    When the block ends normally the manifest lists every file created or changed under the folder since it
    started, and ``INCOMPLETE`` is removed. When it raises, ``INCOMPLETE`` stays and says why (:meth:`abandon`).
    """

    def __init__(self, folder, what: str, outputs=(), *, wait: bool = True, keep=()):
        self.folder, self.what, self.outputs, self.wait = Path(folder), what, tuple(outputs), wait
        self.keep = tuple(Path(k).parts for k in keep)
        self._lock = None
        self._before: dict[str, float] = {}

    # ------------------------------------------------------------------ helpers
    def _kept(self, rel) -> bool:
        """Whether ``rel`` (relative to the folder) is in a kept sub-folder."""
        parts = Path(rel).parts
        return any(parts[:len(k)] == k for k in self.keep if k)

    def _files(self) -> dict[str, float]:
        out = {}
        for p in self.folder.rglob("*"):
            if p.is_file() and p.name not in (INCOMPLETE, MANIFEST, LOCK):
                rel = p.relative_to(self.folder).as_posix()
                if not self._kept(rel):
                    with contextlib.suppress(FileNotFoundError):
                        out[rel] = p.stat().st_mtime_ns
        return out

    def _acquire(self) -> None:
        if fcntl is None:
            return
        self._lock = open(self.folder / LOCK, "a+")          # noqa: SIM115 - held for the whole block
        flags = fcntl.LOCK_EX | (0 if self.wait else fcntl.LOCK_NB)
        try:
            fcntl.flock(self._lock.fileno(), flags)
        except BlockingIOError:
            self._lock.close()
            self._lock = None
            raise RocketflexError(f"{self.folder} is being written by another rocketflex run; wait for it to end "
                                  "or choose another output folder") from None

    def _remove_stale(self) -> None:
        old = []
        manifest = self.folder / MANIFEST
        if manifest.is_file():
            with contextlib.suppress(ValueError, OSError):
                old = [str(p) for p in json.loads(manifest.read_text(encoding="utf-8"))]
        else:
            old = list(self.outputs)
        root = self.folder.resolve()
        for rel in old:
            p = (self.folder / rel)
            if root not in p.resolve().parents:              # a manifest never reaches out of its folder
                continue
            if self._kept(p.resolve().relative_to(root).as_posix()):     # nor into a kept sub-folder
                continue
            with contextlib.suppress(FileNotFoundError, IsADirectoryError, PermissionError):
                p.unlink()
        for p in self.folder.rglob(f".*{_TMP_TAG}*"):        # temporaries of a killed run
            with contextlib.suppress(OSError):
                p.unlink()
        with contextlib.suppress(FileNotFoundError):
            manifest.unlink()

    def _marker(self, reason: str) -> None:
        write_text(self.folder / INCOMPLETE,
                   f"{reason}\n\nThis folder is not a complete result: it was written by {self.what} (process "
                   f"{os.getpid()}, started {time.strftime('%Y-%m-%d %H:%M:%S', time.localtime(self._start))}). "
                   f"Run it again to replace it; this file goes away when a run completes.\n")

    # ------------------------------------------------------------------ protocol
    def __enter__(self) -> ResultFolder:
        self.folder.mkdir(parents=True, exist_ok=True)
        self._start = time.time()
        self._acquire()
        try:
            self._marker("being written")
            self._remove_stale()
            self._before = self._files()
        except BaseException:
            self._release()
            raise
        return self

    def abandon(self, reason: str) -> None:
        """Say in the marker why the folder is incomplete (``"interrupted (SIGINT)"``)."""
        self._marker(reason)

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None:
                now = self._files()
                written = sorted(k for k, v in now.items() if self._before.get(k) != v)
                write_json(self.folder / MANIFEST, written)
                (self.folder / INCOMPLETE).unlink()
            else:
                from rocketflex.signals import interrupt_signal, signal_name

                signum = interrupt_signal(exc)
                reason = (f"interrupted ({signal_name(signum)})" if signum is not None
                          else f"failed: {exc_type.__name__}: {str(exc).strip().splitlines()[0] if str(exc) else ''}")
                with contextlib.suppress(OSError):
                    self._marker(reason)
        finally:
            self._release()

    def _release(self) -> None:
        if self._lock is not None:
            with contextlib.suppress(OSError):
                fcntl.flock(self._lock.fileno(), fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None
