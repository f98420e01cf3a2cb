"""Numpydoc docstrings on the public API, enforced (as python-control's ``docstrings_test.py`` does).

Every name in ``rocketflex.__all__`` and every public result object has a docstring whose first line is a
one-line summary (followed by a blank line). A function, method or class documents each parameter of its
signature under a numpydoc ``Parameters`` section as a ``name : type`` line at the section's indentation
(``*args``/``**kwargs`` spelled with their stars; a class may document its constructor's parameters, e.g. a
dataclass's fields, under ``Attributes`` instead); a ``Parameters`` section names no parameter the signature
lacks. A function that returns a value (a return annotation other than ``None``, or a ``return value``
statement when unannotated) has a ``Returns`` section, a generator a ``Yields`` section. Every public method
and property of the result objects has such a docstring.

The result objects are listed by class name in :data:`RESULT_OBJECTS` and found wherever they live in the
package (modules move between subpackages); :func:`test_result_objects_list_is_complete` checks that the
list holds every rocketflex class a public verb or a listed object's method or property is annotated to
return, so that a new result class cannot escape the check.
"""

from __future__ import annotations

import ast
import functools
import inspect
import pkgutil
import re
import sys
import textwrap
from importlib import import_module

import pytest

import rocketflex as rf

#: result objects handed to users: the classes the verbs of ``rocketflex.__all__`` return, the classes the
#: public methods and properties of those return, and the data objects a user builds to call a verb
RESULT_OBJECTS = (
    # vehicle and mass
    "Vehicle", "Engine", "MassModel", "Part", "MassProperties", "MassTable",
    # structure
    "ModalBasis", "Mode", "ModalSlices", "ModesSummary",
    # propellant and trajectory
    "TankState", "SloshSummary", "NominalTrajectory", "MaxQ",
    # equations of motion and analyses
    "CoupledModel", "SimulationResult", "LoadsEnvelope", "OperatingPoint", "LinearModel",
    "StabilitySweep", "Eigenmode", "LabelRecord", "FlutterSweep", "Boundary", "Crossing", "Flutter4Params",
    # control design
    "AttitudeHold", "Margins", "ClassicalDesign", "Filter", "ManoeuvreSolution",
    # dispersions
    "Dispersion", "Spread", "MonteCarloResult", "FlightDispersion", "FlightSetup", "FlightsResult", "WindDispersion",
    "MeasuredProfile", "WindModel",
)

_HEADER = re.compile(r"^(?P<title>[A-Z][A-Za-z ]*\S)\n(?P<dashes>-{3,})$", re.M)
_NAMES = r"\*{0,2}[A-Za-z_]\w*(?:\s*,\s*\*{0,2}[A-Za-z_]\w*)*"
_ENTRY = re.compile(rf"^(?P<names>{_NAMES})(?P<colon>\s*:\s*(?P<type>.*))?$")


@functools.cache
def _classes() -> dict[str, list[type]]:
    """Every class defined in a rocketflex module, by name (imports every module of the package)."""
    for info in pkgutil.walk_packages(rf.__path__, "rocketflex."):
        import_module(info.name)
    out: dict[str, list[type]] = {}
    for name, module in list(sys.modules.items()):
        if not (name == "rocketflex" or name.startswith("rocketflex.")) or module is None:
            continue
        for obj in vars(module).values():
            if inspect.isclass(obj) and obj.__module__ == name and obj not in out.get(obj.__name__, []):
                out.setdefault(obj.__name__, []).append(obj)
    return out


def _class(name: str) -> type:
    found = _classes().get(name, [])
    assert len(found) == 1, f"{name}: {len(found)} rocketflex classes of that name ({found})"
    return found[0]


def _sections(doc: str) -> dict[str, list[str]]:
    """Numpydoc sections of a (dedented) docstring: title -> body lines (header and dashes excluded)."""
    heads = [m for m in _HEADER.finditer(doc) if len(m["dashes"]) >= len(m["title"])]
    ends = [m.start() for m in heads[1:]] + [len(doc)] * bool(heads)
    return {m["title"]: doc[m.end():end].strip("\n").splitlines() for m, end in zip(heads, ends, strict=True)}


def _entries(body: list[str]) -> tuple[dict[str, str | None], list[str]]:
    """Documented names of a Parameters/Attributes section (name -> type, None without one) and its
    malformed entry lines.

    An entry is a line at the section's base indentation (its least indented line); deeper lines describe the
    entry above them.
    """
    lines = [ln for ln in body if ln.strip()]
    if not lines:
        return {}, []
    base = min(len(ln) - len(ln.lstrip()) for ln in lines)
    names: dict[str, str | None] = {}
    bad = []
    for ln in lines:
        if len(ln) - len(ln.lstrip()) != base:
            continue
        m = _ENTRY.match(ln.strip())
        if m is None or (m["colon"] and not re.match(r"\s+:\s", m["colon"] + " ")) or (
                m["colon"] and not m["type"].strip()):
            bad.append(ln.strip())
            continue
        for n in m["names"].split(","):
            names[n.strip()] = m["type"].strip() if m["colon"] else None
    return names, bad


def _parameters(obj) -> list[str]:
    """Signature parameters to document (``self``/``cls`` and ``_private`` ones left out), stars included."""
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return []
    out = []
    for p in sig.parameters.values():
        if p.name in ("self", "cls") or p.name.startswith("_"):
            continue
        out.append({p.VAR_POSITIONAL: "*", p.VAR_KEYWORD: "**"}.get(p.kind, "") + p.name)
    return out


def _returns_value(fn) -> bool:
    """Whether ``fn`` returns a value: by its annotation, else by a ``return value`` in its own body."""
    ret = inspect.signature(fn).return_annotation
    if ret is not inspect.Signature.empty:
        return ret not in (None, "None")
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(inspect.unwrap(fn))))
    except (OSError, TypeError, SyntaxError):
        return False
    body = tree.body[0]
    stack = list(ast.iter_child_nodes(body))
    while stack:
        node = stack.pop()
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda | ast.ClassDef):
            continue
        if isinstance(node, ast.Return) and node.value is not None and not (
                isinstance(node.value, ast.Constant) and node.value.value is None):
            return True
        if isinstance(node, ast.Yield | ast.YieldFrom):
            return True
        stack.extend(ast.iter_child_nodes(node))
    return False


def _problems(name: str, obj) -> list[str]:
    """What is missing from the numpydoc docstring of a function, method or class."""
    doc = inspect.getdoc(obj) if not inspect.isclass(obj) else inspect.cleandoc(obj.__doc__ or "")
    if inspect.isclass(obj) and doc.startswith(f"{obj.__name__}("):      # a dataclass's generated __doc__
        doc = ""
    if not doc:
        return [f"{name}: no docstring"]
    issues = []
    lines = doc.splitlines()
    if not lines[0].strip() or (len(lines) > 1 and lines[1].strip()):
        issues.append(f"{name}: no one-line summary (first line, then a blank line)")
    sections = _sections(doc)
    params = _parameters(obj)
    if inspect.isclass(obj):
        init = vars(obj).get("__init__")
        init_doc = inspect.getdoc(init) if init is not None and init.__doc__ else ""
        bodies = [sections.get("Parameters"), _sections(init_doc).get("Parameters"), sections.get("Attributes")]
    else:
        bodies = [sections.get("Parameters")]
    documented: dict[str, str | None] = {}
    for body in bodies:
        if body is not None:
            names, bad = _entries(body)
            for n, tp in names.items():         # a type given in any section counts ("x, y / As above.")
                documented[n] = documented.get(n) or tp
            issues += [f"{name}: entry not in numpydoc form 'name : type': {b!r}" for b in bad]
    if params and all(b is None for b in bodies):
        issues.append(f"{name}: no Parameters section for {params}")
    elif params:
        missing = [p for p in params if p not in documented]
        if missing:
            issues.append(f"{name}: parameters not documented: {missing}")
        untyped = [p for p in params if p in documented and not documented[p]]
        if untyped:
            issues.append(f"{name}: parameters without a type: {untyped}")
    if not inspect.isclass(obj) and sections.get("Parameters") is not None:
        extra = [n for n in _entries(sections["Parameters"])[0] if n not in params]
        if extra:
            issues.append(f"{name}: Parameters names what the signature lacks: {extra}")
    if inspect.isfunction(obj) and _returns_value(obj):
        generator = inspect.isgeneratorfunction(inspect.unwrap(obj))
        wanted = ("Yields",) if generator else ("Returns", "Yields")
        if not any(sections.get(w) for w in wanted):
            issues.append(f"{name}: no {' or '.join(wanted)} section")
    return issues


def _members(cls):
    """Public methods and properties defined on ``cls`` itself: (name, function or property getter)."""
    for attr, member in vars(cls).items():
        if attr.startswith("_"):
            continue
        if isinstance(member, staticmethod | classmethod):
            yield attr, member.__func__
        elif isinstance(member, property):
            yield attr, member.fget
        elif isinstance(member, functools.cached_property):
            yield attr, member.func
        elif inspect.isfunction(member):
            yield attr, member


def _good(x, *args, scale: float = 1.0, **kwargs) -> float:
    """Scale ``x``.

    Parameters
    ----------
    x : float
        Value [m].
    *args : tuple
        Ignored.
    scale : float, optional
        Factor [-].
    **kwargs : dict
        Ignored.

    Returns
    -------
    float
        ``scale x`` [m].
    """
    return scale * x


def _bad(x, y, z=None):
    """A summary that
    runs on.

    Parameters
    ----------
    x: float
        No space before the colon.
    y
        No type.
    w : int
        Not a parameter.
    """
    return x


class _BadResult:
    """A result."""

    def __init__(self, a):
        self.a = a

    @property
    def size(self):
        return 1


def test_checker_finds_what_it_checks():
    """The checker passes a numpydoc docstring and names each kind of problem (it can fail)."""
    assert _problems("_good", _good) == []
    issues = _problems("_bad", _bad)
    for expected in ("no one-line summary", "entry not in numpydoc form 'name : type': 'x: float'",
                     "parameters not documented: ['x', 'z']", "parameters without a type: ['y']",
                     "Parameters names what the signature lacks: ['w']", "no Returns or Yields section"):
        assert any(expected in i for i in issues), (expected, issues)
    assert _problems("_BadResult", _BadResult) == ["_BadResult: no Parameters section for ['a']"]
    assert [a for a, fn in _members(_BadResult) if not inspect.getdoc(fn)] == ["size"]


def _surface():
    for name in rf.__all__:
        yield f"rf.{name}", getattr(rf, name)


@pytest.mark.parametrize(("name", "obj"), list(_surface()), ids=lambda v: v if isinstance(v, str) else "")
def test_public_name_has_numpydoc_docstring(name, obj):
    assert _problems(name, obj) == []


@pytest.mark.parametrize("cls_name", RESULT_OBJECTS)
def test_result_object_is_documented(cls_name):
    cls = _class(cls_name)
    issues = _problems(cls_name, cls)
    for attr, fn in _members(cls):
        if isinstance(vars(cls)[attr], property | functools.cached_property):
            doc = inspect.getdoc(fn)
            if not doc:
                issues.append(f"{cls_name}.{attr}: no docstring")
            elif len(doc.splitlines()) > 1 and doc.splitlines()[1].strip():
                issues.append(f"{cls_name}.{attr}: no one-line summary (first line, then a blank line)")
        else:
            issues += _problems(f"{cls_name}.{attr}", fn)
    assert issues == []


def _returned_classes(fn) -> set[str]:
    """Names of the rocketflex classes named in ``fn``'s return annotation."""
    ret = inspect.signature(fn).return_annotation
    text = ret if isinstance(ret, str) else getattr(ret, "__name__", "") if ret is not inspect.Signature.empty else ""
    return {n for n in re.findall(r"\b[A-Z]\w*", text) if n in _classes()}


def test_result_objects_list_is_complete():
    """Every class a public verb, or a listed object's method or property, returns is in RESULT_OBJECTS.

    (Classes reached only through a field, such as ``StabilitySweep.flutter``, are listed by judgement: a
    closure over field annotations would pull in the model's internals, ``Layout``, ``Packer``, ...)
    """
    reached = set()
    todo = [obj for obj in map(functools.partial(getattr, rf), rf.__all__)
            if not (inspect.isclass(obj) and issubclass(obj, Exception))] + [_class(n) for n in RESULT_OBJECTS]
    while todo:
        obj = todo.pop()
        if inspect.isclass(obj):
            if obj.__name__ in reached:
                continue
            reached.add(obj.__name__)
            todo += [fn for _, fn in _members(obj)]
        elif callable(obj):
            todo += [_class(n) for n in _returned_classes(obj)]
    assert sorted(reached - set(RESULT_OBJECTS)) == []


def test_dir_lists_the_lazy_names():
    assert len(set(rf.__all__)) == len(rf.__all__)
    assert set(rf.__all__) <= set(dir(rf))


def test_version():
    assert re.match(r"^\d+\.\d+", rf.__version__)
