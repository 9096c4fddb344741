"""The import graph of imubench/ and baselines/ (tools/import_graph.py) has no cycle and no use of another
module's private names; imubench never imports baselines."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _tool():
    spec = importlib.util.spec_from_file_location("import_graph", ROOT / "tools" / "import_graph.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the class is built
    spec.loader.exec_module(module)
    return module


def test_the_import_graph_has_no_cycle_and_no_private_use() -> None:
    report = _tool().report(ROOT)
    assert report["cycles"] == []
    assert report["private_uses"] == []


def test_imubench_never_imports_baselines() -> None:
    tool = _tool()
    graph = tool.discover(ROOT)
    tool.parse(graph)
    leaks = [
        f"{i.source} -> {i.target}"
        for i in graph.imports
        if i.source.startswith("imubench") and i.target.startswith("baselines")
    ]
    assert leaks == []


def test_the_tool_finds_a_cycle_and_a_private_use(tmp_path: Path) -> None:
    pkg = tmp_path / "imubench"
    pkg.mkdir()
    (tmp_path / "baselines").mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from imubench.b import _helper\n")
    (pkg / "b.py").write_text("def f():\n    from imubench import a\n\ndef _helper():\n    pass\n")
    report = _tool().report(tmp_path)
    assert report["cycles"] == [["imubench.a", "imubench.b"]]
    assert [u.split(": ", 1)[1] for u in report["private_uses"]] == ["imubench.b._helper"]
    assert report["flat_modules"] == ["a.py", "b.py"]


def test_moved_modules_still_import_from_their_old_path_with_a_warning() -> None:
    import importlib

    import pytest

    import imubench
    from imubench.body import kinematics

    for old, new in imubench.MOVED_MODULES.items():
        assert importlib.util.find_spec(new) is not None, f"{old} -> {new}"
    sys.modules.pop("imubench.kinematics", None)
    with pytest.warns(DeprecationWarning, match="moved to imubench.body.kinematics"):
        from imubench.kinematics import forward_kinematics
    assert forward_kinematics is kinematics.forward_kinematics
