"""Source scan of the package (ast): signal names are built and parsed only in ``rocketflex/eom/layout.py``
(docs/architecture.md, "Signal layout"), and no module imports another module's private (underscore) names.

Name parsing is any of

* ``.split(".")``, ``.rsplit(".")``, ``.partition(".")``, ``.rpartition(".")``;
* ``.startswith(p)`` / ``.endswith(p)`` with a prefix ``p`` that is a dotted string (``"slosh."``, ``".y"``), a
  bare name head (``"slosh"``, ``"bend_"``, ``"thrust_misalignment"``), or not a string literal at all (a prefix
  variable or constant: ``FLEX_SLOSH``); file extensions (``".mat"``) and module paths
  (``"rocketflex.study_modules"``) are not signal names.

Files that other work still has to convert are listed in ``PARSING_OFFENDERS`` and ``PRIVATE_IMPORT_OFFENDERS``:
the main tests skip them, and a strict xfail test per list fails as soon as one of them is clean (then remove
it from the list).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "rocketflex"
LAYOUT = "eom/layout.py"
SPLITTERS = {"split", "rsplit", "partition", "rpartition"}
MATCHERS = {"startswith", "endswith"}
FILE_EXTENSIONS = {".mat", ".npz", ".csv", ".json", ".toml", ".png", ".md", ".html", ".txt", ".svg", ".pdf"}
MODULE_PATH = "rocketflex."          # a Python module path (studies.py: the study packages), not a signal name
HEAD = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

#: files (relative to rocketflex/) that still parse signal names, and where
PARSING_OFFENDERS = {
    "analysis/simulate.py": "SimulationResult.signals/summary: prefix matching of output names",
    "analysis/stability.py": "sweep/boundaries: label.startswith('rigid.'), packer names endswith('.zeta')",
    "design/optimal.py": "slosh/load output selection and state scaling by name prefix",
    "models/flutter4.py": "families of coordinate names by split('.')",
    "plots.py": "modes figure: family of 'bend_y.1' by split('.') (moved there from report.py)",
    "report.py": "margins table: label.startswith('slosh')",
}
#: files that still import private names of other modules, and which
PRIVATE_IMPORT_OFFENDERS = {
    "analysis/linearize.py": "_mixing from rocketflex.eom.model (needs a public name there)",
    "design/optimal.py": "_mixing from rocketflex.eom.model",
}


def _sources():
    for path in sorted(PACKAGE.rglob("*.py")):
        yield path.relative_to(PACKAGE).as_posix(), ast.parse(path.read_text(), filename=str(path))


def _literal_strings(node):
    """The string constants of a literal argument (a string or a tuple of strings); None if not all literal."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return [node.value]
    if isinstance(node, ast.Tuple) and all(isinstance(e, ast.Constant) and isinstance(e.value, str)
                                           for e in node.elts):
        return [e.value for e in node.elts]
    return None


def _is_name_prefix(text: str) -> bool:
    if text in FILE_EXTENSIONS or text.startswith(MODULE_PATH):
        return False
    return "." in text or bool(HEAD.match(text))


def parsing_violations(rel: str, tree: ast.AST) -> list[str]:
    out = []
    for node in ast.walk(tree):
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
            continue
        method = node.func.attr
        where = f"{rel}:{node.lineno} {ast.unparse(node)[:80]}"
        if method in SPLITTERS and node.args:
            lit = _literal_strings(node.args[0])
            if lit is not None and lit == ["."]:
                out.append(where)
        elif method in MATCHERS and node.args:
            lit = _literal_strings(node.args[0])
            if lit is None or any(_is_name_prefix(x) for x in lit):
                out.append(where)
    return out


def private_imports(rel: str, tree: ast.AST) -> list[str]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module != "__future__":
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    out.append(f"{rel}:{node.lineno} from {node.module} import {alias.name}")
    return out


def _scan(check, skip):
    return [v for rel, tree in _sources() if rel != LAYOUT and rel not in skip for v in check(rel, tree)]


def _offenders(check, listed):
    return {rel: check(rel, tree) for rel, tree in _sources() if rel in listed}


def test_scan_finds_parsing_and_private_imports():
    """The scan itself: it flags each form of name parsing and a private import, not file suffixes or module paths."""
    src = ("a = n.split('.')\nb = n.rsplit('.', 1)\nc = n.partition('.')\nd = n.startswith('slosh.')\n"
           "e = n.endswith('.y')\nf = n.startswith('bend_')\ng = n.startswith(PREFIXES)\n"
           "h = p.endswith('.mat')\ni = s.split()\nj = s.startswith('[')\nfrom x.y import _z\n"
           "k = m.startswith('rocketflex.study_modules')\n")
    tree = ast.parse(src)
    assert [int(v.split(":")[1].split()[0]) for v in parsing_violations("t.py", tree)] == [1, 2, 3, 4, 5, 6, 7]
    assert private_imports("t.py", tree) == ["t.py:11 from x.y import _z"]


def test_signal_names_are_parsed_only_in_the_layout():
    bad = _scan(parsing_violations, PARSING_OFFENDERS)
    assert not bad, "signal-name parsing outside rocketflex/eom/layout.py:\n" + "\n".join(bad)


def test_no_private_imports_across_modules():
    bad = _scan(private_imports, PRIVATE_IMPORT_OFFENDERS)
    assert not bad, "imports of private names:\n" + "\n".join(bad)


@pytest.mark.xfail(strict=True, reason="files of other work still parse names: " + ", ".join(PARSING_OFFENDERS))
def test_listed_parsing_offenders_are_clean():
    left = {rel: v for rel, v in _offenders(parsing_violations, PARSING_OFFENDERS).items() if v}
    assert not left, left


@pytest.mark.xfail(strict=True, reason="files of other work still import private names: "
                   + ", ".join(PRIVATE_IMPORT_OFFENDERS))
def test_listed_private_import_offenders_are_clean():
    left = {rel: v for rel, v in _offenders(private_imports, PRIVATE_IMPORT_OFFENDERS).items() if v}
    assert not left, left


def test_offender_lists_are_current():
    """Every listed offender still offends (a file that is clean must leave its list, so that it stays clean)."""
    for check, listed in ((parsing_violations, PARSING_OFFENDERS), (private_imports, PRIVATE_IMPORT_OFFENDERS)):
        clean = [rel for rel, v in _offenders(check, listed).items() if not v]
        assert not clean, f"clean now, remove from the list: {clean}"
