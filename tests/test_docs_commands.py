"""Every shell command in README.md and docs/getting-started.md runs as written, in a fresh folder.

Rules (what the test extracts and how it runs it):

* Commands are the lines of the fenced code blocks without a language or marked ``sh``/``bash``/``shell``/``console``
  (``&&`` splits a line into commands), and every inline code span that starts with ``rocketflex ``.
* ``pip install`` and ``pytest`` commands are skipped (installing, and the suite itself). Any other command must be a
  ``rocketflex`` command: a new kind of command in the docs fails here until this test knows how to run it.
* Each document's commands run in their order, in one empty temporary folder, as a reader following the page would
  (so a command may use a file an earlier one wrote, e.g. ``my_rocket.toml``). They run in this process
  through ``rocketflex.cli.main``, with the exit status checked (0); the console script itself is run in a subprocess
  by ``tests/test_cli.py``.
* Quick mode, for cost: ``simulate`` flies ``--t-final 1``; ``sweep`` and ``flutter`` take ``--points 3``; ``study`` and
  ``report`` get ``--quick``. The model of a (vehicle, variant) is built once and shared by the commands (as the
  report shares its models).
* Some commands run only up to the point where they build their first model (``build_model`` raises a marker
  there): that proves that the command parses, that its vehicle loads and that its option values and output paths
  are valid, which is where a command in the docs goes wrong. They are the commands whose full run is elsewhere or
  too long here: ``report`` (``tests/test_report.py`` runs the quick report, about 40 s), ``study NAME``
  (``tests/test_studies.py`` runs each study in quick mode) and ``sweep --param fill`` (every point and every
  boundary refinement re-trims the vehicle: minutes even with 3 points); and a command that, after the quick-mode
  rewriting, is the same as one already run to completion for the other document.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

import rocketflex.eom.model as eom_model
from rocketflex.cli import build_parser, main

ROOT = Path(__file__).resolve().parent.parent
DOCS = ("README.md", "docs/getting-started.md")
SHELL_LANGS = ("", "sh", "bash", "shell", "console")
FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```", re.M | re.S)
INLINE = re.compile(r"`(rocketflex [^`]+)`")


def doc_commands(text: str) -> list[str]:
    """The shell commands of a Markdown text in document order (rules in the module docstring)."""
    found = []                                                   # (position, command)
    outside = text
    for m in FENCE.finditer(text):
        outside = outside[:m.start()] + " " * (m.end() - m.start()) + outside[m.end():]
        if m.group(1) in SHELL_LANGS:
            for k, line in enumerate(m.group(2).splitlines()):
                if line.strip() and not line.lstrip().startswith("#"):
                    found += [(m.start() + k, part.strip()) for part in line.split("&&")]
    found += [(m.start(), m.group(1).strip()) for m in INLINE.finditer(outside)]
    return [cmd for _, cmd in sorted(found, key=lambda pc: pc[0])]


class ModelBuilt(Exception):
    """Raised where a command that is run only up to its first model build would build it."""


def _stops_at_model(argv: list[str]) -> bool:
    return argv[0] in ("report", "study") and "--list" not in argv or (
        argv[0] == "sweep" and "--param" in argv and argv[argv.index("--param") + 1] == "fill")


def _quick(argv: list[str]) -> list[str]:
    def setting(flag: str, value: str) -> list[str]:
        out = list(argv)
        if flag in out:
            del out[out.index(flag):out.index(flag) + 2]
        return out + [flag, value]

    if argv[0] == "simulate":
        return setting("--t-final", "1")
    if argv[0] in ("sweep", "flutter"):
        return setting("--points", "3")
    if argv[0] in ("study", "report") and "--quick" not in argv and "--list" not in argv:
        return argv + ["--quick"]
    return argv


# shared_models (tests/conftest.py): the commands' default builds are tests/problems.py's shared_model, one model per
# vehicle and variant in this process (also shared with the other files' default-vehicle fixtures)


def _run(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:                                    # --help
        return exc.code


def _run_until_model(argv: list[str], monkeypatch) -> int:
    """Run a command up to its first ``build_model`` call (0 if it gets there; a command without a model runs)."""
    def marker(*args, **kwargs):
        raise ModelBuilt

    with monkeypatch.context() as m:
        m.setattr(eom_model, "build_model", marker)
        try:
            return _run(argv)
        except ModelBuilt:
            return 0


_RUN_IN_FULL: set = set()             # quick-mode argvs already run to completion (by the other document)


@pytest.mark.parametrize("doc", DOCS)
def test_every_documented_command_runs(doc, tmp_path, monkeypatch, capsys, shared_models):
    commands = doc_commands((ROOT / doc).read_text())
    assert any(c.startswith("rocketflex ") for c in commands), f"no rocketflex command found in {doc}"
    monkeypatch.chdir(tmp_path)
    ran = []
    for cmd in commands:
        words = shlex.split(cmd)
        if "pip" in words and "install" in words or "pytest" in words:
            continue
        assert words[0] == "rocketflex", f"{doc}: '{cmd}' is not a rocketflex command (see this test's rules)"
        argv = _quick(words[1:])
        full = not _stops_at_model(argv) and tuple(argv) not in _RUN_IN_FULL
        rc = _run(argv) if full else _run_until_model(argv, monkeypatch)
        _, err = capsys.readouterr()
        assert rc == 0, f"{doc}: '{cmd}' (run as 'rocketflex {shlex.join(argv)}') exited {rc}:\n{err}"
        if full and "--out" in argv:
            out = argv[argv.index("--out") + 1]
            assert Path(out).exists(), f"{doc}: '{cmd}' did not write {out}"
        if full:
            _RUN_IN_FULL.add(tuple(argv))
        ran.append(cmd)
    assert ran, f"no command run from {doc}"


def test_extraction_rules():
    text = ("Run\n\n```\npython -m pip install -e . && rocketflex report\n# a comment\n```\n\n"
            "```python\nrocketflex = 1\n```\n\nthen `rocketflex check --export a.toml` and `rocketflex.cli.main`, "
            "`--variant rigid`, and\n\n```sh\nrocketflex summary\n```\n")
    assert doc_commands(text) == ["python -m pip install -e .", "rocketflex report", "rocketflex check --export a.toml",
                                  "rocketflex summary"]
    assert _quick(["simulate", "--t-final", "20", "--out", "x"]) == ["simulate", "--out", "x", "--t-final", "1"]
    assert _quick(["sweep", "--param", "fill", "--points", "8"]) == ["sweep", "--param", "fill", "--points", "3"]
    assert _quick(["study", "--list"]) == ["study", "--list"]
    assert _quick(["report"]) == ["report", "--quick"]
    assert _stops_at_model(["study", "variants", "--quick"]) and not _stops_at_model(["study", "--list"])
    assert _stops_at_model(["sweep", "--param", "fill"]) and not _stops_at_model(["sweep", "--param", "speed"])


def test_gitignore_covers_the_default_outputs():
    """The folders the commands write by default in the working folder (the README's main command writes
    ``report/``, the studies ``out/NAME``) are ignored by git, so following the README leaves a clean checkout."""
    patterns = {line.strip() for line in (ROOT / ".gitignore").read_text().splitlines()}
    parser = build_parser()
    defaults = {parser.parse_args(["report"]).out, "out"}           # study: out/NAME (rocketflex.studies)
    for folder in defaults:
        assert {f"{folder}/", f"/{folder}/"} & patterns, f"{folder}/ is not in .gitignore"
