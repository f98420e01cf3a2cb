"""Ctrl-C (SIGINT) and SIGTERM stop ``rocketflex simulate`` and ``rocketflex report`` promptly (issue 16, items 1-3):
exit status 128 + the signal, one line and no traceback, no process of the command left alive, and the output
folder either complete (simulate: the history so far, status ``interrupted``) or marked ``INCOMPLETE``.

Before the fix: simulate retried CasADi's RuntimeError and went on to ``status: ok``, exit 0, 92 s after Ctrl-C;
report ended with a traceback, and SIGTERM to it left its two spawned workers and the resource tracker alive.

Each case runs the command as a subprocess (VM backend, from tests/conftest.py), waits until it is at work (the
simulation's progress bar; the report's flight workers started), sends the signal and checks the aftermath.
Processes are followed through /proc (psutil is not a dependency), so the module runs on Linux only.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="follows processes through /proc")

ROOT = Path(__file__).resolve().parents[1]
#: s: how long a stopped command may take to exit after the signal. Measured: under 2 s (an IDAS call is aborted
#: at CasADi's next interrupt check; the report's workers get SIGTERM, then SIGKILL after 5 s at most:
#: rocketflex.analysis.parallel.TERMINATE_GRACE); 20 s leaves room on a loaded 2-core machine and is far below
#: the 92 s and 190 s of the issue.
PROMPT = 20.0


def _stat(pid: int) -> tuple[int, str] | None:
    """(parent pid, state) of a live process, None if it is gone or a zombie."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return (int(fields[1]), fields[0]) if fields[0] != "Z" else None


def _descendants(pid: int) -> set[int]:
    parents = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit() and (st := _stat(int(entry))) is not None:
            parents[int(entry)] = st[0]
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        kids = [c for c, pp in parents.items() if pp == p]
        out.update(kids)
        todo += kids
    return out


class _Command:
    """A rocketflex command in a subprocess, its output lines collected as they come."""

    def __init__(self, *args: str):
        # progress bars on (stderr is a pipe here): the tests wait for them to know the work has begun
        env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1", "ROCKETFLEX_PROGRESS": "1"}
        self.proc = subprocess.Popen([sys.executable, "-m", "rocketflex.cli", *args], cwd=ROOT, env=env, text=True,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0)
        self.out: list[str] = []
        self.err: list[str] = []
        self.readers = [threading.Thread(target=self._read, args=(s, d), daemon=True)
                        for s, d in ((self.proc.stdout, self.out), (self.proc.stderr, self.err))]
        for t in self.readers:
            t.start()

    @staticmethod
    def _read(stream, dest) -> None:
        while chunk := os.read(stream.fileno(), 65536):      # as it comes (tqdm redraws a line without a newline)
            dest.append(chunk.decode(errors="replace"))

    def wait_for(self, text: str, timeout: float = 120.0) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if text in "".join(self.out) or text in "".join(self.err):
                return
            if self.proc.poll() is not None:
                pytest.fail(f"ended ({self.proc.returncode}) before {text!r}: {''.join(self.err)[-2000:]}")
            time.sleep(0.05)
        self.proc.kill()
        pytest.fail(f"no {text!r} within {timeout} s")

    def stop(self, signum: int) -> tuple[int, float, set[int]]:
        """Send ``signum``; (exit status, seconds to exit, the processes it had started)."""
        children = _descendants(self.proc.pid)
        t0 = time.monotonic()
        self.proc.send_signal(signum)
        try:
            rc = self.proc.wait(PROMPT + 30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            pytest.fail(f"still running {PROMPT + 30} s after {signum}")
        elapsed = time.monotonic() - t0
        for t in self.readers:
            t.join(5)
        return rc, elapsed, children

    @property
    def stderr(self) -> str:
        return "".join(self.err)


def _alive_after(pids: set[int], timeout: float = 10.0) -> set[int]:
    """The processes of ``pids`` still alive after ``timeout`` s (an orphan's resource tracker exits when its pipe
    closes, a moment after the command)."""
    end = time.monotonic() + timeout
    while True:
        alive = {p for p in pids if _stat(p) is not None}
        if not alive or time.monotonic() > end:
            return alive
        time.sleep(0.1)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_simulate_stops_and_writes_what_it_computed(tmp_path, signum):
    out = tmp_path / "sim"
    # a model cheap to build, integrated at tight tolerances on a fine grid: ~20 s of integration to interrupt
    cmd = _Command("simulate", "--variant", "rigid-slosh", "--t-final", "120", "--rtol", "1e-12", "--atol", "1e-12",
                   "--dt", "0.01", "--out", str(out))
    cmd.wait_for("simulate rigid-slosh")              # the progress bar: the integration has begun
    time.sleep(1.0)
    rc, elapsed, children = cmd.stop(signum)
    name = signal.Signals(signum).name
    assert rc == 128 + signum, cmd.stderr[-3000:]
    assert elapsed < PROMPT, elapsed
    assert "Traceback" not in cmd.stderr and f"rocketflex simulate: interrupted ({name}) at t = " in cmd.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"].startswith(f"interrupted ({name}) at t = ") and summary["t_final"] < 120.0
    assert (out / "history.csv").is_file() and (out / "history.npz").is_file()
    assert not (out / "INCOMPLETE").exists()          # complete: the history so far, marked interrupted
    assert not _alive_after(children)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_report_stops_its_workers_and_marks_its_folder(tmp_path, signum):
    out = tmp_path / "report"
    out.mkdir()
    (out / "report.md").write_text("an older report: every number below comes from this run")
    cmd = _Command("report", "rigid-with-engine", "--quick", "--workers", "2", "--out", str(out))
    cmd.wait_for("report: flights")
    end = time.monotonic() + 60
    while len(_descendants(cmd.proc.pid)) < 2 and time.monotonic() < end:   # the spawned flight workers
        time.sleep(0.1)
    time.sleep(1.0)
    rc, elapsed, children = cmd.stop(signum)
    name = signal.Signals(signum).name
    assert len(children) >= 2, children
    assert rc == 128 + signum, cmd.stderr[-3000:]
    assert elapsed < PROMPT, elapsed
    assert "Traceback" not in cmd.stderr and f"rocketflex report: interrupted ({name})" in cmd.stderr
    assert not _alive_after(children), "worker processes outlived the command"
    assert f"interrupted ({name})" in (out / "INCOMPLETE").read_text()
    assert not (out / "report.md").exists()            # the older report's text is not left beside new figures
