"""Every public name has a docstring and a type in the stub, and the stub names nothing that
is not there; the exception hierarchy is as documented."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import ulvio
from ulvio import _ulvio

STUB = Path(ulvio.__file__).with_name("_ulvio.pyi")


def stub_names() -> tuple[set[str], dict[str, set[str]]]:
    tree = ast.parse(STUB.read_text())
    top: set[str] = set()
    members: dict[str, set[str]] = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            top.add(node.name)
            members[node.name] = {
                n.name for n in node.body if isinstance(n, ast.FunctionDef)
            }
        elif isinstance(node, ast.FunctionDef):
            top.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            top.add(node.target.id)
    return top, members


def public_members(cls: type) -> set[str]:
    return {n for n in vars(cls) if not n.startswith("_")}


def test_every_public_name_has_a_docstring() -> None:
    assert ulvio.__doc__
    for name in ulvio.__all__:
        obj = getattr(ulvio, name)
        if name in ("CORRUPTIONS", "__version__"):
            continue
        assert inspect.getdoc(obj), name
        if inspect.isclass(obj) and not issubclass(obj, BaseException):
            for m in public_members(obj):
                assert inspect.getdoc(getattr(obj, m)), f"{name}.{m}"


def test_the_stub_matches_the_module() -> None:
    top, members = stub_names()
    public = {n for n in dir(_ulvio) if not n.startswith("_")} | {"__version__"}
    assert public == top - {"_Path", "_Image", "_Frames", "_Floats", "_Poses"}
    assert set(ulvio.__all__) == public
    for name, declared in members.items():
        cls = getattr(_ulvio, name)
        if issubclass(cls, BaseException):
            continue
        assert public_members(cls) <= declared, (name, public_members(cls) - declared)
        runtime = public_members(cls) | {n for n in declared if n.startswith("__")}
        assert declared <= runtime, (name, declared - runtime)


def test_exception_hierarchy() -> None:
    assert issubclass(ulvio.InputError, ulvio.Error) and issubclass(ulvio.InputError, ValueError)
    assert issubclass(ulvio.ImuCoverageError, ulvio.InputError)
    assert issubclass(ulvio.FileError, ulvio.Error) and issubclass(ulvio.FileError, OSError)
    assert issubclass(ulvio.NotCalibratedError, RuntimeError)
    for e in (ulvio.Error, ulvio.InputError, ulvio.FileError, ulvio.ImuCoverageError):
        assert e.__module__ == "ulvio"
