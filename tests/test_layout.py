"""The tree's shape: data flows one way, no import cycle within `collect/`, and the lake's files
are read only through `lake/`.

Every import counts, at the top of a module, inside a function (lazy) or under
`TYPE_CHECKING`: a cycle a lazy import hides still makes two modules that cannot be read apart.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("collect", "lake", "queries", "viz")
# what each package may import of ours (DESIGN: collect -> lake -> queries -> viz)
MAY_IMPORT = {
    "collect": {"collect", "lake"},
    "lake": {"lake"},
    "queries": {"queries", "lake"},
    "viz": {"viz", "queries", "lake", "collect"},  # viz.qvalues rebuilds the DQN's states
}


def _module(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Every module of ours that `path` imports, anywhere in it."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        found |= {n for n in names if n.split(".")[0] in PACKAGES}
    return found


def _graph(package: str) -> dict[str, set[str]]:
    files = {_module(p): p for p in (ROOT / package).rglob("*.py")}
    return {
        module: {i for i in _imports(path) if i in files and i != module}
        for module, path in files.items()
    }


def test_no_import_cycle_in_collect() -> None:
    graph = _graph("collect")
    assert len(graph) > 10
    state: dict[str, int] = {}  # 1 on the path, 2 done

    def visit(module: str, path: list[str]) -> None:
        state[module] = 1
        for other in sorted(graph[module]):
            if state.get(other) == 1:
                cycle = path[path.index(other) :] + [other]
                raise AssertionError(f"import cycle: {' -> '.join(cycle)}")
            if other not in state:
                visit(other, path + [other])
        state[module] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])


def test_data_flows_one_way() -> None:
    for package, allowed in MAY_IMPORT.items():
        for path in (ROOT / package).rglob("*.py"):
            bad = {i for i in _imports(path) if i.split(".")[0] not in allowed}
            assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def test_lake_files_are_read_only_through_lake() -> None:
    """`collect/` and `viz/` read committed episodes through `lake.read` (or the catalog), never
    with pyarrow.parquet themselves."""
    for package in ("collect", "viz"):
        for path in (ROOT / package).rglob("*.py"):
            text = path.read_text()
            assert "pyarrow.parquet" not in text, path.relative_to(ROOT)


def test_the_environment_reads_no_learner_setting() -> None:
    """The decision problem is `[control]`: the simulation, the environment and the MDP's parts
    never read `[dqn]` (the learner's section)."""
    for name in ("sim.py", "env.py", "mdp.py", "vector.py", "steps.py", "network.py"):
        text = (ROOT / "collect" / name).read_text()
        assert ".dqn" not in text.replace("collect.dqn", ""), name
