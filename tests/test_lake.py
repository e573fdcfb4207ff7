"""The lake on a real smoke collection: contract, counts, catalog, atomic commits, resume."""

from __future__ import annotations

import shutil
from pathlib import Path

import duckdb
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
from conftest import run_cli
from deltalake import DeltaTable

from collect.network import network_xml
from collect.profile import load_profile
from collect.seeds import eval_seed, train_seed
from collect.sim import import_libsumo
from lake import delta
from lake.catalog import connect
from lake.check import check_lake
from lake.schema import SCHEMAS, TABLES
from lake.writer import episode_files

SMOKE = load_profile("smoke")
# episodes per scenario: baseline, eval, keep and random on the evaluation seeds, then training
PER_SCENARIO = (len(SMOKE.phases) - 1) * SMOKE.eval.episodes + SMOKE.train.episodes


def test_every_file_has_the_contract_schema(smoke_lake: Path) -> None:
    for table in TABLES:
        files = [f.path(smoke_lake, table) for f in delta.committed_files(smoke_lake, table)]
        assert len(files) == len(SMOKE.scenarios) * PER_SCENARIO
        for f in files:
            assert pq.read_schema(f).equals(SCHEMAS[table]), f
    assert (smoke_lake / "runs" / "run=smoke" / "run.json").exists()
    # the run keeps the network it drove on, for replays
    network = network_xml(SMOKE.ring)
    kept = (smoke_lake / "runs" / "run=smoke" / "ring.net.xml").read_text()
    # the same network, but for netconvert's header comment (when and where it was generated)
    assert kept[kept.index("<net ") :] == network[network.index("<net ") :]


def test_rows_are_vehicles_times_steps(smoke_lake: Path) -> None:
    phases = (
        ("baseline", range(SMOKE.eval.episodes), eval_seed),
        ("eval", range(SMOKE.eval.episodes), eval_seed),
        ("train", range(SMOKE.train.episodes), train_seed),
    )
    with connect(smoke_lake) as con:
        for phase, episodes, seed_of in phases:
            rows = con.execute(
                "select e.scenario, e.episode, e.rows, e.n_vehicles, e.seed, "
                "(select count(*) from steps s where s.scenario = e.scenario "
                "and s.phase = e.phase and s.episode = e.episode) as counted, "
                "(select count(distinct t) from steps s where s.scenario = e.scenario "
                "and s.phase = e.phase and s.episode = e.episode) as steps "
                "from episodes e where phase = ? order by all",
                [phase],
            ).fetchall()
            assert len(rows) == len(SMOKE.scenarios) * len(episodes)
            for _scenario, episode, n_rows, n_vehicles, seed, counted, steps in rows:
                assert steps == SMOKE.n_steps(phase)
                assert n_rows == counted == n_vehicles * SMOKE.n_steps(phase)
                assert seed == seed_of(SMOKE, episode)


def test_catalog_reads_partitions_with_keys_from_any_directory(smoke_lake: Path, tmp_path) -> None:
    query = (
        "select run, phase, scenario, count(distinct episode) as episodes from steps "
        "group by all order by scenario, phase"
    )
    result = run_cli("lake", "--lake", str(smoke_lake.resolve()), "sql", query, cwd=tmp_path)
    assert "d25_av50" in result.stdout and "d70_av75" in result.stdout
    # a plain DuckDB client: the views' paths are relative to the lake, searched from there
    con = duckdb.connect(str(smoke_lake / "catalog.duckdb"), read_only=True)
    con.execute("set file_search_path = ?", [str(smoke_lake.resolve())])
    got = con.sql(query).fetchall()
    counts = {
        "baseline": SMOKE.eval.episodes,
        "eval": SMOKE.eval.episodes,
        "keep": SMOKE.eval.episodes,
        "random": SMOKE.eval.episodes,
        "seek": SMOKE.eval.episodes,
        "train": SMOKE.train.episodes,
    }
    assert got == [
        ("smoke", p, s, counts[p]) for s in sorted(SMOKE.scenarios) for p in sorted(counts)
    ]
    types = dict(con.sql("select column_name, column_type from (describe steps)").fetchall())
    assert types["cls"] == "VARCHAR" and types["t"] == "FLOAT" and types["lane"] == "TINYINT"
    con.close()


def test_data_tests_return_no_rows(smoke_lake: Path) -> None:
    with connect(smoke_lake) as con:
        for sql in (
            "select run, phase, scenario, episode, t, veh from steps "
            "group by all having count(*) > 1",
            "select * from steps where run is null or phase is null or scenario is null "
            "or episode is null or t is null or veh is null",
            "select * from steps where lane not between 0 and 2 or pos_m < 0 or pos_m >= 1000",
            "select * from steps where (leader is null) != (gap_m is null)",
            "select * from steps where gap_m < 0",  # no vehicle ever overlaps its leader
            "select * from steps where phase = 'baseline' "
            "and (action is not null or reward is not null)",
            "select * from steps s anti join vehicles v using (run, phase, scenario, episode, veh)",
        ):
            assert con.sql(sql).fetchall() == [], sql


def test_a_share_under_a_filter_on_partition_columns_divides_by_the_filtered_rows(
    smoke_lake: Path,
) -> None:
    """Per-lane counts over their sum per (phase, class), under a filter on the partition
    columns: DuckDB 2.0.1's `window_self_join` rewrite summed over every scenario instead
    (61,000 AV rows for 12,000 on this lake), so ringlake's connections turn it off
    (`lake.catalog.SAFE_OPTIMIZERS`)."""
    table = pl.read_parquet(smoke_lake / "steps" / "**" / "*.parquet", hive_partitioning=True)
    scenario = table["scenario"].min()
    kept = table.filter(pl.col("phase").is_in(["eval", "keep"]) & (pl.col("scenario") == scenario))
    expected = dict(
        kept.group_by("phase", "cls").len().select(pl.concat_str("phase", "cls"), "len").iter_rows()
    )
    with connect(smoke_lake) as con:
        rows = con.execute(
            """
            with per_lane as (
                select phase, cls, lane, count(*) as n
                from steps
                where phase in ('eval', 'keep') and scenario = ?
                group by all
            )
            select phase || cls, sum(n) over (partition by phase, cls) from per_lane
            """,
            [scenario],
        ).fetchall()
    assert len(rows) >= 2 * len(expected) and len(expected) == 4
    for key, total in rows:
        assert total == expected[key], (key, total, expected[key])


def test_steps_hash_recomputes_from_the_file(smoke_lake: Path) -> None:
    report = check_lake(smoke_lake, hashes=True)
    assert report.ok, report.problems
    assert report.episodes == len(SMOKE.scenarios) * PER_SCENARIO


def test_parquet_reads_and_writes_beside_libsumo(tmp_path: Path) -> None:
    """libsumo warns about its Arrow version; Parquet I/O in the same process still works."""
    libsumo = import_libsumo()
    assert libsumo.isLibsumo()
    table = pa.table({"x": pa.array([1.5, 2.5], pa.float32())})
    pq.write_table(table, tmp_path / "x.parquet", compression="zstd")
    assert pq.read_table(tmp_path / "x.parquet").equals(table)


def test_worker_count_does_not_change_the_lake(smoke_lake: Path, tmp_path: Path) -> None:
    other = tmp_path / "lake"
    run_cli("ringlake", "collect", "--profile", "smoke", "--lake", str(other), "--workers", "1")

    def hashes(lake: Path) -> set:
        with connect(lake) as con:
            return set(
                con.sql("select scenario, episode, rows, steps_sha256 from episodes").fetchall()
            )

    assert hashes(other) == hashes(smoke_lake)
    # a second run of the same collection skips everything and duplicates nothing
    again = run_cli(
        "ringlake", "collect", "--profile", "smoke", "--lake", str(other), "--workers", "1"
    )
    committed = len(SMOKE.scenarios) * PER_SCENARIO
    assert f"0 episode(s) written, {committed} already committed" in again.stdout
    assert hashes(other) == hashes(smoke_lake)


def test_an_interrupted_episode_is_invisible_and_an_open_session_keeps_its_snapshot(
    smoke_lake: Path, tmp_path: Path
) -> None:
    lake = tmp_path / "lake"
    shutil.copytree(smoke_lake, lake)
    key = ("smoke", "baseline", "d70_av75", 1)
    before = episode_files(lake, *key)
    # as a writer killed between its steps and its episodes commits leaves it
    record = [f for f in delta.committed_files(lake, "episodes") if f.key == key]
    delta.remove_files(lake, "episodes", record, "test: an interrupted episode")
    run_cli("lake", "--lake", str(lake), "catalog")

    def visible(con: duckdb.DuckDBPyConnection) -> int:
        return con.execute(
            "select count(distinct (scenario, episode)) from steps where phase = 'baseline'"
        ).fetchall()[0][0]

    held = connect(lake)
    assert visible(held) == 2 * SMOKE.eval.episodes - 1
    result = run_cli("lake", "--lake", str(lake), "check")
    assert "committed without its episodes record" in result.stdout
    # the run's next collection withdraws the orphan files and redoes the episode, same hash
    run_cli("ringlake", "collect", "--profile", "smoke", "--lake", str(lake), "--workers", "1")
    after = episode_files(lake, *key)
    assert after["steps"] != before["steps"]  # a new writer, a new file
    assert before["steps"].exists()  # the old one stays: older versions name it
    assert visible(held) == 2 * SMOKE.eval.episodes - 1  # the open session keeps its snapshot
    held.close()
    with connect(lake) as con:
        assert visible(con) == 2 * SMOKE.eval.episodes
    query = "select scenario, phase, episode, steps_sha256 from episodes order by all"
    with connect(smoke_lake) as a, connect(lake) as b:
        assert a.sql(query).fetchall() == b.sql(query).fetchall()
    report = check_lake(lake, hashes=True)
    assert report.ok and not report.notes, (report.problems, report.notes)
    # every version of every table reads, with deltalake and with polars
    for table in TABLES:
        latest = delta.open_table(lake, table).version()
        for version in range(latest + 1):
            n = pl.scan_delta(str(lake / table), version=version).select(pl.len()).collect()
            files = delta.files(DeltaTable(str(lake / table), version=version))
            rows = sum(pq.ParquetFile(f.path(lake, table)).metadata.num_rows for f in files)
            assert n.item() == rows, (table, version)
    # time travel: the catalog pinned to version 1 of the episodes table holds its one record
    run_cli("lake", "--lake", str(lake), "catalog", "--as-of", "1")
    with connect(lake) as con:
        assert con.sql("select count(*) from episodes").fetchall()[0][0] == 1
        pinned = "select version from lake_snapshot where table_name = 'episodes'"
        assert con.sql(pinned).fetchall()[0][0] == 1


def test_code_version_reads_the_commit_in_a_checkout_a_worktree_and_packed_refs(tmp_path):
    """The run's `code_version` is the checked-out commit, whether the code runs from the main
    checkout (loose or packed ref), a linked worktree on a branch or a detached one."""
    import subprocess

    from lake.writer import code_version

    def git(*args, cwd=tmp_path / "repo"):
        out = subprocess.run(
            ["git", "-c", "user.name=t", "-c", "user.email=t@t", *args],
            cwd=cwd,
            check=True,
            capture_output=True,
            text=True,
        )
        return out.stdout.strip()

    repo = tmp_path / "repo"
    repo.mkdir()
    git("init", "-q", "-b", "main")
    (repo / "f").write_text("1")
    git("add", "f")
    git("commit", "-q", "-m", "one")
    first = git("rev-parse", "HEAD")
    (repo / "f").write_text("2")
    git("commit", "-q", "-am", "two")
    second = git("rev-parse", "HEAD")
    assert first != second
    assert code_version(repo) == second
    git("worktree", "add", "-q", "--detach", str(tmp_path / "detached"), first)
    assert code_version(tmp_path / "detached") == first
    git("worktree", "add", "-q", "-b", "side", str(tmp_path / "branch"), first)
    assert code_version(tmp_path / "branch") == first
    git("pack-refs", "--all")
    assert not (repo / ".git" / "refs" / "heads" / "main").exists()
    assert code_version(repo) == second
    assert code_version(tmp_path / "branch") == first
    assert code_version(tmp_path) == "unknown"
