"""A catalog that grows with the lake (`lake.growth`, `ringlake catalog`): after new commits it
computes only the new episodes' rows, and what it holds is what a full rebuild holds, row for row;
a changed code or profile, or a retracted episode, rebuilds it in full and says so."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import duckdb
import pytest
from conftest import run_cli

from bench.catalog import add_run, link_copy
from lake.growth import grow_catalog
from lake.layout import catalog_path, run_json_path
from lake.writer import retract_episode
from queries.install import APPENDABLE, MANIFEST, WHOLE, grow, install, sql_files


def _tables(path: Path) -> dict[str, list[tuple]]:
    """Every table of the catalog at `path`, its rows in one order."""
    with duckdb.connect(str(path), read_only=True) as con:
        names = [n for (n,) in con.execute("select table_name from duckdb_tables()").fetchall()]
        return {n: con.execute(f"select * from {n} order by all").fetchall() for n in sorted(names)}


def _same(a: object, b: object) -> bool:
    """Equal, floats within 1e-12 of each other (relative): DuckDB sums a float column in the
    order its threads deliver the rows, so two builds of the same table (two full rebuilds
    too) can differ in the last digit or two of a sum, e.g. 89.20665575902687 and ...689."""
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-12) or (a != a and b != b)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return a == b


def test_every_table_is_appended_per_episode_or_replaced_whole() -> None:
    """A table `install` creates is either per episode (appended) or of the runs' profiles
    (replaced whole): one of neither would hold only the new episodes' rows once grown."""
    files = sql_files()
    tables = [n for n in MANIFEST if "create or replace table" in files[n].read_text()]
    assert sorted(tables) == sorted((*APPENDABLE, *WHOLE))


@pytest.fixture
def lake(smoke_lake: Path, tmp_path: Path) -> Path:
    """A writable copy of the smoke lake with its catalog built in full."""
    copy = tmp_path / "lake"
    link_copy(smoke_lake, copy)
    assert grow(copy).full  # the copy has no catalog
    return copy


def test_the_grown_catalog_is_a_full_rebuild_row_for_row(lake: Path, tmp_path: Path) -> None:
    before = _tables(catalog_path(lake))
    added = add_run(lake, "smoke", "added", 10)
    assert added == 10
    grown = grow(lake)
    assert not grown.full and grown.added == 10, grown
    kept = tmp_path / "grown.duckdb"
    shutil.copyfile(catalog_path(lake), kept)
    rebuilt = grow(lake, full=True)
    assert rebuilt.full and "--full" in rebuilt.reason
    got, want = _tables(kept), _tables(catalog_path(lake))
    assert list(got) == list(want)
    for name in want:
        assert len(got[name]) == len(want[name]), name
        wrong = [(g, w) for g, w in zip(got[name], want[name], strict=True) if not _same(g, w)]
        assert not wrong, (name, wrong[:2])
    for name in APPENDABLE:  # the new run's rows were computed, the old ones kept
        assert len(want[name]) > len(before[name]), name
    # nothing new: the catalog grows by nothing, and the CLI says what it did
    done = run_cli("ringlake", "catalog", "--lake", str(lake))
    assert "(incremental: 0 new episodes appended" in done.stdout, done.stdout
    assert _same(_tables(catalog_path(lake)), want)


def test_a_changed_code_or_profile_or_a_retracted_episode_rebuilds_in_full(lake: Path) -> None:
    other = grow_catalog(lake, install, APPENDABLE, "another code")
    assert other.full and "code" in other.reason
    assert grow(lake).full  # back to this code: in full again
    path = run_json_path(lake, "smoke")
    recorded = json.loads(path.read_text())
    recorded["profile"]["sim"]["loading_s"] += 1.0
    path.write_text(json.dumps(recorded))
    done = run_cli("ringlake", "catalog", "--lake", str(lake))
    assert "full rebuild: the profile or code version of run smoke changed" in done.stdout
    assert not grow(lake).full
    with duckdb.connect(str(catalog_path(lake)), read_only=True) as con:
        key = con.execute(
            "select run, phase, scenario, episode from episode_records where phase = 'eval' "
            "order by all limit 1"
        ).fetchone()
    assert retract_episode(lake, *key)
    gone = grow(lake)
    assert gone.full and "no longer committed" in gone.reason, gone
