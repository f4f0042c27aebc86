"""The type stub matches the extension, and the installed package says it is typed."""

from __future__ import annotations

import ast
import importlib.resources

import gpugym._gpugym as ext


def _stub() -> ast.Module:
    return ast.parse((importlib.resources.files("gpugym") / "_gpugym.pyi").read_text())


def test_the_package_ships_py_typed_and_the_stub():
    root = importlib.resources.files("gpugym")
    assert (root / "py.typed").is_file()
    assert (root / "_gpugym.pyi").is_file()


def test_the_stub_names_what_the_extension_has():
    tree = _stub()
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    constants = {t.id for n in tree.body if isinstance(n, ast.AnnAssign) for t in [n.target]}
    classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
    assert set(classes) == {"Batch", "Policy"}
    public = {k for k in dir(ext) if not k.startswith("_")}
    assert public - set(classes) == functions | constants, "module-level names differ from the stub"
    for name, cls in classes.items():
        members = {n.name for n in cls.body if isinstance(n, ast.FunctionDef)} - {"__init__"}
        have = {k for k in dir(getattr(ext, name)) if not k.startswith("_")}
        assert have == members, f"{name}: only in the extension: {have - members}; only in the stub: {members - have}"
