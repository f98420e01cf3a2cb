"""Source scan of the package (ast): signal names are built and parsed only in ``rocketflex/eom/layout.py``
(docs/architecture.md, "Signal layout"), and no module imports another module's private (underscore) names.

Name parsing is any of

* ``.split(".")``, ``.rsplit(".")``, ``.partition(".")``, ``.rpartition(".")``;
* ``.startswith(p)`` / ``.endswith(p)`` with a prefix ``p`` that is a dotted string (``"slosh."``, ``".y"``), a
  bare name head (``"slosh"``, ``"bend_"``, ``"thrust_misalignment"``), or not a string literal at all (a prefix
  variable or constant: ``FLEX_SLOSH``); file extensions (``".mat"``) and module paths
  (``"rocketflex.study_modules"``) are not signal names.

A module-level string constant passed as the prefix (``STOP_PREFIX = "failed: stop condition "``) is judged by its
value. Functions in ``rocketflex/eom`` and ``rocketflex/analysis`` are at most :data:`MAX_FUNCTION_LINES` long
(issue 10's acceptance bound: each piece of physics or analysis is a short function; ``pyproject.toml`` bounds
statements and complexity for the whole package).
"""

from __future__ import annotations

import ast
import re
from importlib import import_module
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "rocketflex"
LAYOUT = "eom/layout.py"
SPLITTERS = {"split", "rsplit", "partition", "rpartition"}
MATCHERS = {"startswith", "endswith"}
FILE_EXTENSIONS = {".mat", ".npz", ".csv", ".json", ".toml", ".png", ".md", ".html", ".txt", ".svg", ".pdf"}
MODULE_PATH = "rocketflex."          # a Python module path (studies.py: the study packages), not a signal name
HEAD = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

#: the packages whose functions are bounded in length, and the bound [lines, def to last line]
SHORT_FUNCTION_PACKAGES = ("eom", "analysis")
MAX_FUNCTION_LINES = 80


#: the studies and bench scripts: ``import rocketflex as rf`` and public names only (issue 10, "habits"); what they
#: still import from submodules, by file, exactly (names with no public equivalent yet: the study helpers
#: ``nominal_flight`` and ``plots``, the closed loop of the attitude hold, and the internals a benchmark times)
SCRIPTS = ("studies/*/*.py", "bench/*.py")
SUBMODULE_IMPORTS = {
    "bench/flights.py": (
        "rocketflex.analysis.flights.FlightSetup", "rocketflex.analysis.flights.QUICK_HALF_WINDOW",
        "rocketflex.analysis.flights.QUICK_MODES", "rocketflex.analysis.flights._prepared",
        "rocketflex.analysis.flights.flight_row", "rocketflex.analysis.parallel.map_ordered",
    ),
    "bench/idas_newton.py": (
        "rocketflex.analysis.simulate._Evaluators", "rocketflex.analysis.simulate._consistent_accelerations",
        "rocketflex.analysis.simulate._dae", "rocketflex.analysis.simulate._integrator_options",
        "rocketflex.analysis.simulate.step_cap",
    ),
    "bench/idas_vs_bdf.py": (
        "rocketflex.casadi_tools.on_backend", "rocketflex.runtime",
    ),
    "bench/modes.py": (
        "rocketflex.structure.assembly.assemble", "rocketflex.structure.build.beam_model",
    ),
    "bench/monte_carlo.py": (
        "rocketflex.analysis.dispersion.LIN_OUTPUTS", "rocketflex.analysis.dispersion.Setup",
        "rocketflex.analysis.dispersion._flutter_speed", "rocketflex.analysis.dispersion.dispersed_linear_model",
        "rocketflex.analysis.dispersion.draw_samples", "rocketflex.analysis.dispersion.evaluate_sample",
        "rocketflex.analysis.dispersion.prepared", "rocketflex.analysis.parallel.map_ordered",
        "rocketflex.analysis.stability.closed_loop",
    ),
    "bench/simulate.py": (
        "rocketflex.analysis.simulate.step_cap", "rocketflex.casadi_tools", "rocketflex.runtime",
    ),
    "bench/sweep.py": (
        "rocketflex.analysis.linearize.DEFAULT_OUTPUTS", "rocketflex.analysis.linearize.accelerations",
        "rocketflex.analysis.linearize.assemble", "rocketflex.analysis.linearize.lean_evaluators",
        "rocketflex.analysis.linearize.linear_function", "rocketflex.analysis.linearize.select_outputs",
        "rocketflex.analysis.stability", "rocketflex.casadi_tools.quat_multiply", "rocketflex.runtime",
    ),
    "studies/aeroelasticity/study.py": (
        "rocketflex.plots.mode_shapes", "rocketflex.plots.time_histories", "rocketflex.studies.nominal_flight",
    ),
    "studies/control_design/study.py": (
        "rocketflex.analysis.stability.closed_loop", "rocketflex.design.classical.REFERENCE",
        "rocketflex.design.lqr.apply_gain", "rocketflex.design.margins.bode",
        "rocketflex.design.margins.margins_of_loop", "rocketflex.design.margins.nichols",
    ),
    "studies/coupling/study.py": (
        "rocketflex.plots.time_histories", "rocketflex.studies.nominal_flight",
    ),
    "studies/flutter_boundary/study.py": (
        "rocketflex.analysis.stability.fill_at", "rocketflex.plots.vg_vf",
        "rocketflex.structure.build.DEFAULT_MODES",
    ),
    "studies/flutter_with_slosh/study.py": (
        "rocketflex.analysis.eigen.eig_first_order", "rocketflex.analysis.eigen.label_eigenvectors",
        "rocketflex.analysis.eigen.modal_properties", "rocketflex.analysis.stability.closed_loop",
        "rocketflex.models.flutter4.flutter4_matrices", "rocketflex.models.flutter4.params_from_vehicle",
        "rocketflex.models.flutter4.synthetic_params", "rocketflex.models.flutter4.time_response",
        "rocketflex.plots.time_histories", "rocketflex.plots.vg_vf",
    ),
    "studies/dispersed_flights/study.py": (
        "rocketflex.analysis.flights.QUICK_HALF_WINDOW", "rocketflex.analysis.flights.QUICK_MODES",
        "rocketflex.analysis.flights.histograms", "rocketflex.analysis.flights.write_envelopes",
    ),
    "studies/monte_carlo/study.py": (
        "rocketflex.analysis.dispersion.summarize",
    ),
    "studies/rigid_vs_coupled/study.py": (
        "rocketflex.analysis.simulate.ALPHA_GATE_AIRSPEED", "rocketflex.analysis.stability.closed_loop",
        "rocketflex.plots.time_histories", "rocketflex.studies.nominal_flight",
    ),
    "studies/sloshing/study.py": (
        "rocketflex.plots.time_histories", "rocketflex.studies.nominal_flight",
    ),
    "studies/variants/study.py": (
        "rocketflex.analysis.simulate.ALPHA_GATE_AIRSPEED", "rocketflex.eom.model.VARIANTS",
        "rocketflex.studies.nominal_flight",
    ),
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


def _module_constants(tree: ast.AST) -> dict[str, str]:
    """Module-level names bound to a string literal (``STOP_PREFIX = "failed: ..."``)."""
    out = {}
    for node in getattr(tree, "body", []):
        value = node.value if isinstance(node, ast.Assign | ast.AnnAssign) else None
        targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
        if isinstance(value, ast.Constant) and isinstance(value.value, str):
            out.update({t.id: value.value for t in targets if isinstance(t, ast.Name)})
    return out


def parsing_violations(rel: str, tree: ast.AST) -> list[str]:
    out = []
    constants = _module_constants(tree)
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
            arg = node.args[0]
            lit = [constants[arg.id]] if isinstance(arg, ast.Name) and arg.id in constants else _literal_strings(arg)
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


def long_functions(rel: str, tree: ast.AST, limit: int = MAX_FUNCTION_LINES) -> list[str]:
    return [f"{rel}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)" for node in ast.walk(tree)
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and node.end_lineno - node.lineno + 1 > limit]


def submodule_imports(tree: ast.AST) -> set[str]:
    """``module.name`` of every ``from rocketflex... import name`` and every ``import rocketflex.<module>``."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "rocketflex":
            out |= {f"{node.module}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("rocketflex.")}
    return out


def _scripts():
    root = PACKAGE.parent
    for pattern in SCRIPTS:
        for path in sorted(root.glob(pattern)):
            yield path.relative_to(root).as_posix(), ast.parse(path.read_text(), filename=str(path))


def _scan(check):
    return [v for rel, tree in _sources() if rel != LAYOUT for v in check(rel, tree)]


def test_scan_finds_parsing_and_private_imports():
    """The scan itself: it flags each form of name parsing and a private import, not file suffixes or module paths."""
    src = ("a = n.split('.')\nb = n.rsplit('.', 1)\nc = n.partition('.')\nd = n.startswith('slosh.')\n"
           "e = n.endswith('.y')\nf = n.startswith('bend_')\ng = n.startswith(PREFIXES)\n"
           "h = p.endswith('.mat')\ni = s.split()\nj = s.startswith('[')\nfrom x.y import _z\n"
           "k = m.startswith('rocketflex.study_modules')\n")
    tree = ast.parse(src)
    assert [int(v.split(":")[1].split()[0]) for v in parsing_violations("t.py", tree)] == [1, 2, 3, 4, 5, 6, 7]
    assert private_imports("t.py", tree) == ["t.py:11 from x.y import _z"]


def test_scan_judges_module_constants_by_their_value():
    """A prefix constant that is a signal-name prefix is parsing; one that is a message is not."""
    src = ("FLEX = 'slosh.'\nSTOP: str = 'failed: stop condition '\nn = 3\n"
           "a = x.startswith(FLEX)\nb = x.startswith(STOP)\nc = x.startswith(n)\n")
    tree = ast.parse(src)
    assert [int(v.split(":")[1].split()[0]) for v in parsing_violations("t.py", tree)] == [4, 6]


def test_scan_finds_long_functions():
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES - 1))
    tree = ast.parse(f"def short():\n{body}\n\ndef long():\n{body}\n    x = 0\n")
    assert long_functions("t.py", tree) == [f"t.py:{MAX_FUNCTION_LINES + 2} long ({MAX_FUNCTION_LINES + 1} lines)"]


def test_signal_names_are_parsed_only_in_the_layout():
    bad = _scan(parsing_violations)
    assert not bad, "signal-name parsing outside rocketflex/eom/layout.py:\n" + "\n".join(bad)


def test_no_private_imports_across_modules():
    bad = _scan(private_imports)
    assert not bad, "imports of private names:\n" + "\n".join(bad)


def test_no_long_functions_in_eom_and_analysis():
    """No function in rocketflex/eom or rocketflex/analysis longer than MAX_FUNCTION_LINES."""
    bad = [v for rel, tree in _sources() if rel.split("/")[0] in SHORT_FUNCTION_PACKAGES
           for v in long_functions(rel, tree)]
    assert {rel.split("/")[0] for rel, _ in _sources()} >= set(SHORT_FUNCTION_PACKAGES)
    assert not bad, f"functions over {MAX_FUNCTION_LINES} lines:\n" + "\n".join(bad)


def test_scan_finds_submodule_imports():
    tree = ast.parse("import rocketflex as rf\nimport rocketflex.plots\nfrom rocketflex import runtime\n"
                     "from rocketflex.eom.model import build_model, VARIANTS\nfrom numpy import pi\n")
    assert submodule_imports(tree) == {"rocketflex.plots", "rocketflex.runtime", "rocketflex.eom.model.build_model",
                                       "rocketflex.eom.model.VARIANTS"}


def test_studies_and_bench_use_public_names():
    """Studies and bench scripts import only ``rocketflex`` (as rf) but for the listed submodule imports, exactly:
    a new one fails, and so does a listed one that is gone (then remove it from the list)."""
    found = {rel: tuple(sorted(v)) for rel, tree in _scripts() if (v := submodule_imports(tree))}
    assert found == SUBMODULE_IMPORTS


def test_listed_submodule_imports_have_no_public_name():
    """A listed import whose object ``rocketflex`` exports is to be used as ``rf.<name>`` instead."""
    import rocketflex as rf

    public = []
    for rel, names in SUBMODULE_IMPORTS.items():
        for full in names:
            module, _, name = full.rpartition(".")
            if name in rf.__all__ and getattr(import_module(module), name, None) is getattr(rf, name):
                public.append(f"{rel}: {full} is rf.{name}")
    assert not public, public
