"""Command-line flags of the pipeline settings, built from :data:`steadyframe.config.OPTIONS`.

Flags, their choices (read from the registries) and the defaults their help
shows (read from the ``default`` preset) come from the one options table, so
the command line cannot drift from the code.
"""

from __future__ import annotations

import argparse
import dataclasses

from .config import OPTIONS, PRESETS, option_choices, option_default

__all__ = ["add_pipeline_options", "pipeline_options"]


def _field_type(name: str):
    o = OPTIONS[name]
    cls = type(getattr(PRESETS["default"], o.section))
    for f in dataclasses.fields(cls):
        if f.name == o.field:
            default = f.default
            if f.type in ("int | None", "float | None") or default is None:
                return int if "int" in str(f.type) else float
            return type(default)
    raise KeyError(name)  # pragma: no cover - the table names real fields


def _shown(value) -> str:
    return "none" if value is None else ("''" if value == "" else str(value))


def add_pipeline_options(p: argparse.ArgumentParser, *,
                         names: list[str] | None = None) -> dict[str, argparse._ArgumentGroup]:
    """Add a flag for every flat option with a command-line spelling (or only ``names``).

    Every flag defaults to None, so an option left out keeps the preset's
    value.  Returns the argument groups by title, for callers adding more.
    Stages that installed plugins register are loaded first, so their names
    are valid choices.
    """
    from ._registry import load_plugins

    load_plugins()
    p.add_argument("--preset", default="default", choices=list(PRESETS),
                   help="named settings; every flag below overrides it (default: %(default)s)")
    groups: dict[str, argparse._ArgumentGroup] = {}
    for name, o in OPTIONS.items():
        if o.flag == "" or (names is not None and name not in names):
            continue
        g = groups.get(o.group) or groups.setdefault(o.group, p.add_argument_group(o.group))
        flags = (o.flag or "--" + name.replace("_", "-")).split("/")
        typ = _field_type(name)
        default = option_default(name)
        if typ is bool:
            if default:
                g.add_argument(*flags, dest=name, action="store_false", default=None,
                               help=f"do not {o.help[0].lower()}{o.help[1:]}" if flags[0].startswith("--no-")
                               else o.help)
            else:
                g.add_argument(*flags, dest=name, action="store_true", default=None, help=o.help)
            continue
        g.add_argument(*flags, dest=name, type=typ, choices=option_choices(name), metavar=o.metavar,
                       default=None, help=f"{o.help} (default: {o.shown_default or _shown(default)})")
    if names is None:  # --vidstab, --vidstab-python: other stabilizers' options, under the flags above
        from .compat import add_compat_flags

        add_compat_flags(p)
    return groups


def pipeline_options(args: argparse.Namespace) -> dict:
    """The flat options given on the command line (None for those left out).

    ``--vidstab`` / ``--vidstab-python`` options fill in those the flags left out.
    """
    from .compat import compat_cli_options

    return compat_cli_options(args, {name: getattr(args, name) for name in OPTIONS if hasattr(args, name)})
