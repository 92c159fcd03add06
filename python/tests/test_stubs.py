"""The type stubs (stlc/__init__.pyi) describe exactly what the native module has."""

import ast
import inspect
import pathlib

import stlc

STUB = pathlib.Path(__file__).resolve().parents[1] / "stlc" / "__init__.pyi"


def stub_tree():
    return ast.parse(STUB.read_text())


def test_every_public_name_is_in_the_stub_and_back():
    tree = stub_tree()
    top = set()
    for node in tree.body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef)):
            top.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            top.add(node.target.id)
    top -= {"ArrayLike", "Trajectory"}
    assert top == set(stlc.__all__)


def test_every_class_member_is_in_the_stub_and_back():
    for node in stub_tree().body:
        if not isinstance(node, ast.ClassDef):
            continue
        cls = getattr(stlc, node.name)
        if issubclass(cls, BaseException):
            continue
        stubbed = set()
        for item in node.body:
            if isinstance(item, ast.FunctionDef):
                stubbed.add(item.name)
            elif isinstance(item, ast.AnnAssign):
                stubbed.add(item.target.id)
        real = {n for n in dir(cls) if not n.startswith("_")}
        assert stubbed == real, node.name


def test_stubbed_keywords_are_the_real_ones():
    for node in stub_tree().body:
        if not isinstance(node, ast.ClassDef) or node.name != "Mission":
            continue
        for item in node.body:
            if not isinstance(item, ast.FunctionDef) or item.name in {"plan"}:
                continue
            real = getattr(stlc.Mission, item.name)
            if isinstance(real, property) or not callable(real):
                continue
            sig = inspect.signature(real)
            want = [a.arg for a in item.args.args + item.args.kwonlyargs]
            assert list(sig.parameters) == want, item.name


def test_the_stubbed_plan_settings_are_the_accepted_ones():
    import re

    import pytest

    from conftest import SPECS

    m = stlc.load(SPECS / "reach_avoid.stl", agents=2)
    with pytest.raises(TypeError) as info:
        m.plan(bogus=1)
    listed = re.search(r"the settings are ([a-z_, ]+), besides", str(info.value)).group(1)
    settings = listed.split(", ")
    plan = next(
        item
        for node in stub_tree().body
        if isinstance(node, ast.ClassDef) and node.name == "Mission"
        for item in node.body
        if isinstance(item, ast.FunctionDef) and item.name == "plan"
    )
    stubbed = [a.arg for a in plan.args.kwonlyargs]
    assert stubbed == ["seed", "solver", "starts", "threads", "progress", *settings]
