"""``python -m benchmarks NAME [args]``: run one benchmark; with no name or an
unknown one, list the benchmarks and exit with status 2."""

from __future__ import annotations

import importlib
import sys

from . import available


def _listing() -> str:
    names = available()
    width = max(map(len, names), default=0)
    lines = ["usage: python -m benchmarks NAME [options]   (NAME --help for its options)", "", "benchmarks:"]
    lines += [f"  {name:<{width}}  {text}" for name, text in names.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark named by ``argv[0]`` with the rest of ``argv``; its exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_listing())
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in available():
        print(f"unknown benchmark {name!r}\n\n{_listing()}", file=sys.stderr)
        return 2
    module = importlib.import_module(f"{__package__}.{name}")
    return int(module.main(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
