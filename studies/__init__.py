"""The reproducible studies, one sub-package each (``study.py`` and a README of findings).

Installed inside the package as ``rocketflex.study_modules`` (``pyproject.toml``: package-dir), so that
``rocketflex study`` and ``rocketflex report`` work from a plain ``pip install .``; the registry is
:mod:`rocketflex.studies`.
"""
