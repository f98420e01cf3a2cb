"""The test suite evaluates CasADi Functions in the virtual machine: compiling the full model to C takes minutes
(docs/performance.md); tests/test_compiled.py compares the two backends on a small model."""

import os

os.environ.setdefault("ROCKETFLEX_BACKEND", "vm")
