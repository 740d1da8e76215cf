"""The layering contract: cli -> reports -> pipeline -> identification -> model, never upward.

Every import statement of every module (function-level ones included) is
parsed; a module may import ``vscreen.<layer>`` only for its own layer or a
lower one. This is the same contract as an import-linter "layers" contract,
checked without the extra dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("cli", "reports", "pipeline", "identification", "model")
"""Top to bottom."""


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
    return out


def _layer_of(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] == "vscreen" and len(parts) > 1 and parts[1] in LAYERS:
        return parts[1]
    return None


@pytest.mark.parametrize("layer", LAYERS)
def test_imports_point_down(layer):
    rank = LAYERS.index(layer)
    files = sorted((ROOT / layer).rglob("*.py"))
    assert files, f"no modules in {layer}/"
    bad = []
    for path in files:
        for line, module in _imports(path):
            target = _layer_of(module)
            if target is not None and LAYERS.index(target) < rank:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {module}")
            if module.split(".")[0] in LAYERS:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports the bare name {module}")
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


def test_contract_catches_an_upward_import(tmp_path):
    """The parser sees function-level imports, so the test above can fail."""
    mod = tmp_path / "m.py"
    mod.write_text("def f():\n    from vscreen.pipeline.h5store import StoreError\n")
    assert [_layer_of(m) for _, m in _imports(mod)] == ["pipeline"]


def test_packaging_maps_every_layer():
    text = (ROOT / "pyproject.toml").read_text()
    for layer in LAYERS:
        assert f'"vscreen.{layer}" = "{layer}"' in text, layer
