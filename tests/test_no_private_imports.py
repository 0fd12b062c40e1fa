"""No module of lmcore imports another module's underscore name: what one module needs of
another is public and documented (docs/architecture.md, "No private passages")."""

import ast
from pathlib import Path

import lmcore

PACKAGE = Path(lmcore.__file__).resolve().parent


def _private_imports(root: Path) -> list[str]:
    found = []
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (
                    node.level or (node.module or "").startswith("lmcore")):
                found += [f"{path.relative_to(root.parent)}:{node.lineno}: {a.name}"
                          for a in node.names
                          if a.name.startswith("_") and not a.name.startswith("__")]
            # an attribute reached through another module: lmcore.x._name or module._name
            if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                    and not node.attr.startswith("__") and isinstance(node.value, ast.Attribute)
                    and _dotted(node.value).startswith("lmcore.")):
                found.append(f"{path.relative_to(root.parent)}:{node.lineno}: "
                             f"{_dotted(node.value)}.{node.attr}")
    return found


def _dotted(node) -> str:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
    return ".".join(reversed(parts))


def test_no_module_imports_another_modules_private_name():
    assert _private_imports(PACKAGE) == []


def test_the_walk_finds_a_private_import(tmp_path):
    # the check itself can fail: a planted module that imports a private name is caught
    pkg = tmp_path / "lmcore"
    pkg.mkdir()
    (pkg / "a.py").write_text("_hidden = 1\n")
    (pkg / "b.py").write_text("from lmcore.a import _hidden\nfrom .a import _hidden as h\n"
                              "import lmcore.a\nx = lmcore.a._hidden\n")
    found = _private_imports(pkg)
    assert len(found) == 3, found
