"""Collection of the docstring examples (``--doctest-modules`` over src/steadyframe,
see pyproject.toml): a module that imports an optional library at import time is
left out where that library is not installed."""

import importlib.util

#: module -> the optional library it imports at import time
_NEEDS = {"src/steadyframe/features/superpoint/_net.py": "torch"}

collect_ignore = [path for path, lib in _NEEDS.items() if importlib.util.find_spec(lib) is None]
