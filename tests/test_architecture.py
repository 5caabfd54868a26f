"""Enforce docs/architecture.md: layered imports and no plotting/CLI libraries in numerical layers."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "helideck"
FORBIDDEN_LOW = {"matplotlib", "typer", "rich", "click"}


def _layers() -> dict[str, int]:
    text = (ROOT / "docs" / "architecture.md").read_text()
    rows = re.findall(r"^\|\s*(\d+)\s*\|\s*`(helideck\.[a-z_]+)`\s*\|", text, flags=re.M)
    assert len(rows) >= 9, "layer table not found in docs/architecture.md"
    return {pkg: int(n) for n, pkg in rows}


def _package_of(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "helideck" or len(parts) < 2:
        return None
    return ".".join(parts[:2])


def _modules(src: Path = SRC):
    for path in src.rglob("*.py"):
        rel = path.relative_to(src.parent).with_suffix("")
        name = ".".join(rel.parts)
        if name.endswith(".__init__"):
            name = name[: -len(".__init__")]
        yield name, path


def _imports(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        top = node in tree.body
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, top
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module, top


def test_layer_table_covers_every_package():
    layers = _layers()
    pkgs = {p.name for p in SRC.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    pkgs |= {p.stem for p in SRC.glob("*.py") if p.stem != "__init__"}
    missing = {f"helideck.{p}" for p in pkgs} - set(layers) - {"helideck.data"}
    assert not missing, f"packages missing from docs/architecture.md: {sorted(missing)}"


def layer_violations(src: Path = SRC) -> list[str]:
    layers = _layers()
    bad = []
    for mod, path in _modules(src):
        own = _package_of(mod)
        if own is None or own == "helideck.data":
            continue
        lvl = layers[own]
        for imp, _ in _imports(path):
            tgt = _package_of(imp)
            if tgt is None or tgt == own or tgt == "helideck.data":
                continue
            if tgt not in layers:
                bad.append(f"{mod} imports unknown package {imp}")
            elif layers[tgt] >= lvl:
                bad.append(f"{mod} (layer {lvl}) imports {imp} (layer {layers[tgt]})")
    return bad


def test_imports_respect_layers():
    bad = layer_violations()
    assert not bad, "\n".join(bad)


def test_numerical_layers_do_not_import_ui_or_plotting_at_module_level():
    layers = _layers()
    bad = []
    for mod, path in _modules():
        own = _package_of(mod)
        if own is None or layers.get(own, 99) > 7:
            continue
        for imp, top in _imports(path):
            if top and imp.split(".")[0] in FORBIDDEN_LOW:
                bad.append(f"{mod} imports {imp}")
    assert not bad, "\n".join(bad)


def test_the_checker_catches_a_violation(tmp_path):
    """The rule can fail: run the same checker on a small tree with an upward import."""
    pkg = tmp_path / "helideck"
    (pkg / "kinematics").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "kinematics" / "__init__.py").write_text("from helideck.params import Design\n")
    (pkg / "kinematics" / "bad.py").write_text("def f():\n    import helideck.cli.app\n")
    bad = layer_violations(pkg)
    assert bad == ["helideck.kinematics.bad (layer 2) imports helideck.cli.app (layer 9)"]
