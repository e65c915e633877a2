"""Write ``docs/configuration.md``: every setting a user can override, per section, with its default.

    python scripts/config_reference.py

The sections of the world and the setup's components are offered by every command; a command's own sections by
that command only (``COMMAND_SECTIONS``). Each section's description is its schema's docstring
(``mssearch/config.py``). ``tests/test_config.py`` checks that the page names every setting of every command.
"""

from __future__ import annotations

import inspect
from pathlib import Path

from omegaconf import OmegaConf

from mssearch.cli import compose_config
from mssearch.cli.experiment import user_leaves
from mssearch.config import COMMAND_SECTIONS, Config

PAGE = Path(__file__).resolve().parents[1] / "docs" / "configuration.md"


def _summary(schema: type) -> str:
    return " ".join(line.strip() for line in (inspect.getdoc(schema) or "").splitlines()).strip()


def page() -> str:
    composed = {command: compose_config([f"command={command}"]) for command in COMMAND_SECTIONS}
    owners: dict[str, list[str]] = {}
    for command, sections in COMMAND_SECTIONS.items():
        for section in sections:
            owners.setdefault(section, []).append(command.replace("_", " "))
    leaves = sorted({leaf for cfg in composed.values() for leaf in user_leaves(cfg)})
    lines = [
        "# Configuration",
        "",
        "Every setting a user can override (`KEY=VALUE` after the command), by section, with its default. The",
        "world's sections and the setup's components are offered by every command; a command's own sections by",
        "that command only: `mssearch eval sac.lr=0.1` is an error naming `eval`'s own. Schemas and their",
        "documentation: `mssearch/config.py`; the work cell's constants that no user sets: `mssearch/sim/cell.py`.",
        "Written by `python scripts/config_reference.py`.",
        "",
        "| command | settings |",
        "|---|---|",
    ]
    lines += [f"| {command.replace('_', ' ')} | {len(user_leaves(cfg))} |" for command, cfg in composed.items()]
    schema_of = {name: field.type for name, field in Config.__dataclass_fields__.items()}
    sections: dict[str, list[str]] = {}
    for leaf in leaves:
        sections.setdefault(leaf.split(".")[0] if "." in leaf else "", []).append(leaf)
    order = list(Config.__dataclass_fields__)
    for section, keys in sorted(sections.items(), key=lambda item: order.index(item[0]) if item[0] else -1):
        title = section or "top level"
        lines += ["", f"## {title}", ""]
        if section in owners:
            lines.append(f"Offered by: {', '.join(owners[section])}.")
        else:
            lines.append("Offered by every command.")
        kind = schema_of.get(section)
        if section and isinstance(kind, str):
            import mssearch.config as schemas

            schema = getattr(schemas, kind.split(" |")[0], None)
            if schema is not None:
                lines += ["", _summary(schema)]
        lines += ["", "| setting | default |", "|---|---|"]
        for key in keys:
            cfg = next(cfg for cfg in composed.values() if key in user_leaves(cfg))
            value = OmegaConf.select(cfg, key)
            value = OmegaConf.to_container(value) if OmegaConf.is_config(value) else getattr(value, "value", value)
            lines.append(f"| `{key}` | `{value}` |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    PAGE.write_text(page())
    print(f"wrote {PAGE}")
