"""`make bench`, catalog part: what a catalog that grows with the lake costs against a rebuild.

On a copy of the lake (its data files hard-linked, its logs and runs copied; the lake itself is
left alone), the catalog is built in full, then one run of 10 episodes is added (10 committed
episodes of the lake's first run, baseline and eval first, committed again through the real
writer as run `bench_added` with that run's profile), and `ringlake catalog`'s build is timed
twice: grown (only the 10 episodes' rows computed, `lake.growth`) and rebuilt in full.
`catalog_rebuild_incremental_vs_full` is the first against the second in CPU time (user + system
of the process, all of DuckDB's threads; steadier than wall time on a shared machine), beside the
same in wall time.

The base the run is added to. The figure is meant for a lake that grows by one run a day, where
a rebuild pays for every earlier run; the bench lake is one run of 65 episodes, to which 10 are
10/75 of the rows, so that even a grown build without any fixed cost would be 0.13 of a rebuild.
So the base is the bench lake with its runs committed BASE_COPIES (4) more times under other
names (`copy_runs`: the same files hard-linked, each episode committed to the Delta tables as
the writer commits it, so the logs grow as a real lake's do; 325 episodes, 50.7 M rows, the lake
after 32 such runs of 10): the bench takes the lake's own files rather than collecting more, which
would lengthen `make bench` by a minute per 65 episodes and every other bench's lake with it. The
same figures on the lake as it is (`_plain`, no copies) are measured first and recorded beside
(`--copies 0` measures only those); `catalog_base_episodes` is the base's size.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from bench.record import figure, print_figures, record_figures
from lake import delta
from lake.growth import Growth
from lake.layout import NETWORK_FILE, TABLES, run_json_path
from lake.schema import STEPS, lake_root
from lake.writer import EpisodeWriter, file_sha256, write_run
from queries.install import grow

ADDED_RUN = "bench_added"
ADDED_EPISODES = 10
# the lake's runs committed this many more times into the base the run is added to (the module
# says why)
BASE_COPIES = 4
# the phases whose episodes an added run copies first: the ones the catalog's tables hold
PHASE_ORDER = {"baseline": 0, "eval": 1}


def link_copy(lake: Path, copy: Path) -> None:
    """`lake` copied to `copy` for writing: data files hard-linked (never written again), the
    Delta logs and runs copied, the catalog and checkpoints left out."""

    def link_or_copy(src: str, dst: str) -> None:
        if src.endswith(".parquet") and "_delta_log" not in src:
            try:
                os.link(src, dst)
                return
            except OSError:
                pass  # another file system: a copy
        shutil.copy2(src, dst)

    ignore = shutil.ignore_patterns("catalog.duckdb*", "checkpoints", ".*")
    shutil.copytree(lake, copy, copy_function=link_or_copy, ignore=ignore)


def add_run(lake: Path, source: str, run: str, episodes: int = ADDED_EPISODES) -> int:
    """Commit `episodes` committed episodes of run `source` (baseline and eval first) again as
    run `run`, with `source`'s profile, through the real writer; returns how many."""
    records = sorted(
        (f for f in delta.committed_files(lake, "episodes") if f.run == source),
        key=lambda f: (PHASE_ORDER.get(f.phase, len(PHASE_ORDER)), f.phase, f.scenario, f.episode),
    )[:episodes]
    write_run(lake, run, json.loads(run_json_path(lake, source).read_text())["profile"])
    for f in records:
        steps = pq.read_table(f.path(lake, "steps")).cast(STEPS)
        vehicles = pq.read_table(f.path(lake, "vehicles"))
        (record,) = pq.read_table(f.path(lake, "episodes")).to_pylist()
        with EpisodeWriter(lake, run, f.phase, f.scenario, f.episode) as w:
            for batch in steps.to_batches():
                w.write_steps(batch)
            w.commit(vehicles, record)
    return len(records)


def copy_runs(lake: Path, copies: int) -> int:
    """Commit every committed episode of the lake's runs `copies` more times, each time as run
    `<run>_copy<k>` with its run's profile: its files hard-linked (a data file holds no run,
    the path does) and committed one episode at a time as the writer commits (steps, vehicles,
    then the record that makes it committed); returns the episodes committed."""
    records = delta.committed_files(lake, "episodes")
    runs = sorted({f.run for f in records})
    for k in range(1, copies + 1):
        for run in runs:
            recorded = run_json_path(lake, run)
            network = recorded.parent / NETWORK_FILE
            beside = {NETWORK_FILE: network.read_bytes()} if network.is_file() else None
            profile = json.loads(recorded.read_text())["profile"]
            write_run(lake, f"{run}_copy{k}", profile, beside)
        for f in records:
            g = replace(f, run=f"{f.run}_copy{k}")
            for table in TABLES:
                g.path(lake, table).parent.mkdir(parents=True, exist_ok=True)
                os.link(f.path(lake, table), g.path(lake, table))
            for table in TABLES:  # the record last: it makes the episode committed
                path = g.path(lake, table)
                delta.commit_file(lake, table, g, file_sha256(path), table == "episodes")
    return copies * len(records)


def _timed_build(lake: Path, full: bool) -> tuple[Growth, float, float]:
    t0, c0 = time.perf_counter(), time.process_time()
    growth = grow(lake, full=full)
    return growth, time.perf_counter() - t0, time.process_time() - c0


def growth_figures(lake: Path, copies: int = BASE_COPIES, suffix: str = "") -> list[dict[str, Any]]:
    """Figures: the grown catalog's build against a full rebuild, CPU and wall time, on a copy
    of the lake with its runs committed `copies` more times (`copy_runs`), and the base's size
    in episodes; `suffix` ends their names."""
    runs = sorted(p.parent.name.removeprefix("run=") for p in lake.glob("runs/run=*/run.json"))
    if not runs:
        raise SystemExit(f"{lake}: no run to add a run from")
    with tempfile.TemporaryDirectory(prefix="ringlake-bench-") as tmp:
        copy = Path(tmp) / "lake"
        link_copy(lake, copy)
        copy_runs(copy, copies)
        base = len(delta.committed_files(copy, "episodes"))
        _timed_build(copy, full=True)  # the catalog before the run is added
        added = add_run(copy, runs[0], ADDED_RUN)
        grown, grown_s, grown_cpu_s = _timed_build(copy, full=False)
        if grown.full or grown.added != added:
            raise AssertionError(f"the catalog did not grow by {added} episodes: {grown}")
        _, full_s, full_cpu_s = _timed_build(copy, full=True)
    name = "catalog_rebuild_incremental_vs_full" + suffix
    goal = "<= 0.1" if not suffix else "-"
    return [
        figure(name, grown_cpu_s, "s", full_cpu_s, goal),
        figure(f"{name}_wall", grown_s, "s", full_s, "-"),
        figure(f"catalog_base_episodes{suffix}", base, "episodes", base // (copies + 1), "-"),
    ]


def parser() -> argparse.ArgumentParser:
    """The argument parser of `python -m bench.catalog` (`main` runs what it parses)."""
    parser = argparse.ArgumentParser(prog="python -m bench.catalog", description=__doc__)
    parser.add_argument("--lake", help="lake root (default: $RINGLAKE_LAKE or data/lake)")
    parser.add_argument(
        "--copies",
        type=int,
        default=BASE_COPIES,
        help=f"times the lake's runs are copied into the base (default {BASE_COPIES}; "
        "0: the lake as it is, measured alone)",
    )
    parser.add_argument("--record", action="store_true", help="merge into reports/bench.json")
    return parser


def main(argv: list[str] | None = None) -> None:
    command = parser()
    args = command.parse_args(argv)
    lake = lake_root(args.lake)
    if args.copies < 0:
        command.error(f"--copies {args.copies}: must be 0 or more")
    if args.copies == 0:
        figures = growth_figures(lake, 0)
    else:
        figures = growth_figures(lake, 0, "_plain") + growth_figures(lake, args.copies)
    print_figures(figures)
    if args.record:
        record_figures(figures)


if __name__ == "__main__":
    main()
