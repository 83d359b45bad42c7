"""Nothing but the CLI's own modules imports `glider_adcp_nav.cli` (the house rule)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _imports_cli(source: str, package: tuple) -> bool:
    """Whether `source` (a module of `package`, e.g. ("glider_adcp_nav", "nodes"))
    imports glider_adcp_nav.cli or one of its modules."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the module's package
                base = package[:len(package) - node.level + 1]
                name = ".".join(base + ((node.module,) if node.module else ()))
            else:
                name = node.module or ""
            names = [name] + [f"{name}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        if any(n == "glider_adcp_nav.cli" or n.startswith("glider_adcp_nav.cli.")
               for n in names):
            return True
    return False


def test_no_module_outside_the_cli_imports_it():
    sources = [p for d in ("glider_adcp_nav", "msg_adapters") for p in (ROOT / d).rglob("*.py")
               if "cli" not in p.relative_to(ROOT).parts]
    assert len(sources) > 20
    package = lambda p: p.relative_to(ROOT).parts[:-1]  # noqa: E731
    assert [str(p.relative_to(ROOT)) for p in sources
            if _imports_cli(p.read_text(), package(p))] == []
    # The check sees the upward import nodes/recorded.py used to have, in every spelling.
    nodes = ("glider_adcp_nav", "nodes")
    for line in ("from ..cli.navigate import state_position_at",
                 "from ..cli import navigate", "import glider_adcp_nav.cli.navigate",
                 "from glider_adcp_nav.cli import main"):
        assert _imports_cli(line, nodes), line
    assert not _imports_cli("from ..estimators.mission import navigate_records", nodes)
