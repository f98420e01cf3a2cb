"""The install lists every package: a plain ``pip install .`` (not editable) must carry every subpackage and the
studies (``rocketflex.study_modules``, mapped from the repository's ``studies/``). ``.ci/run`` proves the
non-editable install end to end (``study`` and ``report`` from a fresh venv, outside the repository)."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _discovered() -> set[str]:
    pk = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "rocketflex").rglob("__init__.py")}
    for p in (ROOT / "studies").rglob("__init__.py"):
        rel = p.parent.relative_to(ROOT / "studies").parts
        pk.add(".".join(("rocketflex", "study_modules", *rel)))
    return pk


def test_pyproject_lists_every_package():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert set(config["packages"]) == _discovered()
    assert config["package-dir"] == {"rocketflex.study_modules": "studies"}


def test_every_study_is_a_package():
    from rocketflex.studies import STUDIES

    for name in STUDIES:
        assert (ROOT / "studies" / name / "__init__.py").is_file(), name
        assert (ROOT / "studies" / name / "study.py").is_file(), name
