"""docs/architecture.md keeps one line for each module of src/drpose, so the layout description cannot go stale."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SRC = REPO / "src" / "drpose"


def test_architecture_names_every_module_and_no_missing_one():
    text = (REPO / "docs" / "architecture.md").read_text()
    named = set(re.findall(r"`([a-z_0-9/]+\.py)`", text))
    packages = set(re.findall(r"`([a-z_0-9]+)/`", text))  # a package described on one line as `pkg/`
    modules = {str(p.relative_to(SRC)) for p in SRC.rglob("*.py") if p.name not in ("__init__.py", "__main__.py")}
    assert len(modules) > 50
    undocumented = sorted(m for m in modules if m not in named and m.split("/")[0] not in packages)
    assert undocumented == []
    gone = sorted(m for m in named if "/" in m and (SRC / m.split("/")[0]).is_dir() and not (SRC / m).is_file())
    assert gone == []
