"""The background lane's bookkeeping (tests/conftest.py): which runs a test starts, from the
fixtures it uses; and the test modules' declarations that it reads, checked from their source."""

import ast
from pathlib import Path
from types import SimpleNamespace

from conftest import _background_runs, _spot_smoke

TESTS = Path(__file__).resolve().parent


def _item(fixtures, **module):
    return SimpleNamespace(fixturenames=list(fixtures), module=SimpleNamespace(**module))


def test_a_test_starts_only_the_runs_its_fixtures_read():
    runs = {"a": "make_a", "b": "make_b"}
    readers = {"read_a": "a", "read_b": "b"}
    # Without BACKGROUND_READERS every test of the module reads every run: a test may ask for
    # a reader fixture only while it runs (request.getfixturevalue, tests/test_notebooks.py).
    assert _background_runs(_item(["tmp_path"], BACKGROUND=runs)) == runs
    assert _background_runs(_item(["tmp_path"], BACKGROUND=runs, BACKGROUND_READERS=readers)) == {}
    both = _item(["read_b", "background", "read_a"], BACKGROUND=runs, BACKGROUND_READERS=readers)
    assert list(_background_runs(both)) == ["a", "b"]  # in the module's order of readers
    one = _item(["read_b", "background"], BACKGROUND=runs, BACKGROUND_READERS=readers)
    assert _background_runs(one) == {"b": "make_b"}
    smoke = _item(["spot_smoke_run", "background"])
    assert _background_runs(smoke) == {"spot_smoke": _spot_smoke}


def _module_names(tree: ast.Module) -> tuple[dict, dict, set]:
    """BACKGROUND's keys, BACKGROUND_READERS and the fixtures a test module defines."""
    found, fixtures = {}, set()
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name):
            if node.targets[0].id in ("BACKGROUND", "BACKGROUND_READERS"):
                keys = [ast.literal_eval(k) for k in node.value.keys]
                values = [
                    v.value if isinstance(v, ast.Constant) else None for v in node.value.values
                ]
                found[node.targets[0].id] = dict(zip(keys, values, strict=True))
        if isinstance(node, ast.FunctionDef) and any(
            "fixture" in ast.unparse(d) for d in node.decorator_list
        ):
            fixtures.add(node.name)
    return found.get("BACKGROUND", {}), found.get("BACKGROUND_READERS"), fixtures


def test_every_module_that_names_readers_reads_through_them_alone():
    """A module with BACKGROUND_READERS names a fixture for each of its runs, and no test there
    asks for a run or a fixture while it runs (the split would not see it: the test would sort
    with those that read nothing and wait for the lane in the middle of the suite)."""
    seen = 0
    for path in sorted(TESTS.glob("test_*.py")):
        text = path.read_text()
        tree = ast.parse(text)
        runs, readers, fixtures = _module_names(tree)
        if readers is None:
            continue
        seen += 1
        assert sorted(readers.values()) == sorted(runs), path.name
        assert set(readers) <= fixtures, f"{path.name}: {set(readers) - fixtures} not fixtures"
        assert "getfixturevalue" not in text, path.name
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef) and node.name.startswith("test_"):
                assert "background.result" not in ast.unparse(node), f"{path.name}: {node.name}"
    assert seen >= 2  # tests/test_distributed.py, tests/test_gpu_run.py
