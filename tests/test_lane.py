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
    assert _background_runs(_item(["tmp_path"], BACKGROUND=runs)) == {}
    assert _background_runs(_item(["background"], BACKGROUND=runs)) == runs  # no readers named
    both = _item(["read_b", "background", "read_a"], BACKGROUND=runs, BACKGROUND_READERS=readers)
    assert list(_background_runs(both)) == ["a", "b"]  # in the module's order of readers
    one = _item(["read_b", "background"], BACKGROUND=runs, BACKGROUND_READERS=readers)
    assert _background_runs(one) == {"b": "make_b"}
    smoke = _item(["spot_smoke_run", "background"])
    assert _background_runs(smoke) == {"spot_smoke": _spot_smoke}


def _module_names(path: Path) -> tuple[dict, dict, set]:
    """BACKGROUND's keys, BACKGROUND_READERS and the fixtures a test module defines."""
    tree = ast.parse(path.read_text())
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


def test_every_module_with_several_runs_names_a_fixture_for_each():
    seen = 0
    for path in sorted(TESTS.glob("test_*.py")):
        runs, readers, fixtures = _module_names(path)
        if len(runs) < 2:
            continue
        seen += 1
        assert readers is not None, f"{path.name}: BACKGROUND_READERS missing"
        assert sorted(readers.values()) == sorted(runs), path.name
        assert set(readers) <= fixtures, f"{path.name}: {set(readers) - fixtures} not fixtures"
    assert seen >= 2  # tests/test_distributed.py, tests/test_gpu_run.py
