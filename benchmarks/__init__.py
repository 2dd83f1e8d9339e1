"""steadyframe's benchmarks: the programs that print the tables of docs/benchmarks.md.

Run one from the repository root with the project's interpreter::

    .venv/bin/python -m benchmarks                 # list the benchmarks
    .venv/bin/python -m benchmarks NAME --help     # its options
    .venv/bin/python -m benchmarks NAME [options]

Each benchmark is a module ``benchmarks/NAME.py`` whose ``main(argv=None)``
returns the exit status; modules whose name starts with ``_`` are helpers
(``_common``: the shared options and output helpers; ``_peers``: the peer
stabilizers).  Importing this package imports nothing but the standard library.
"""

from __future__ import annotations

import ast
from pathlib import Path

__all__ = ["available"]

_HERE = Path(__file__).resolve().parent


def available() -> dict[str, str]:
    """Name -> one-line description of every benchmark, sorted by name.

    Read from the modules' docstrings without importing them, so listing the
    benchmarks does not load OpenCV, PyTorch or steadyframe.
    """
    out = {}
    for path in sorted(_HERE.glob("*.py")):
        if path.name.startswith("_"):
            continue
        doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
        out[path.stem] = doc.strip().split("\n\n", 1)[0].replace("\n", " ")
    return out
