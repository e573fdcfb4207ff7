"""`make bench`, catalog part: what a catalog that grows with the lake costs against a rebuild.

On a copy of the lake (its data files hard-linked, its logs and runs copied; the lake itself is
left alone), the catalog is built in full, then one run of 10 episodes is added (10 committed
episodes of the lake's first run, baseline and eval first, committed again through the real
writer as run `bench_added` with that run's profile), and `ringlake catalog`'s build is timed
twice: grown (only the 10 episodes' rows computed, `lake.growth`) and rebuilt in full.
`catalog_rebuild_incremental_vs_full` is the first against the second in CPU time (user + system
of the process, all of DuckDB's threads; steadier than wall time on a shared machine), beside the
same in wall time.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from bench.record import figure, print_figures, record_figures
from lake import delta
from lake.growth import Growth, grow_catalog
from lake.layout import run_json_path
from lake.schema import STEPS, lake_root
from lake.writer import EpisodeWriter, write_run
from queries.install import APPENDABLE, code_stamp, install

ADDED_RUN = "bench_added"
ADDED_EPISODES = 10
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


def _timed_build(lake: Path, full: bool) -> tuple[Growth, float, float]:
    t0, c0 = time.perf_counter(), time.process_time()
    growth = grow_catalog(lake, install, APPENDABLE, code_stamp(), full=full)
    return growth, time.perf_counter() - t0, time.process_time() - c0


def growth_figures(lake: Path) -> list[dict[str, Any]]:
    """Figures: the grown catalog's build against a full rebuild, CPU and wall time."""
    runs = sorted(p.parent.name.removeprefix("run=") for p in lake.glob("runs/run=*/run.json"))
    if not runs:
        raise SystemExit(f"{lake}: no run to add a run from")
    with tempfile.TemporaryDirectory(prefix="ringlake-bench-") as tmp:
        copy = Path(tmp) / "lake"
        link_copy(lake, copy)
        _timed_build(copy, full=True)  # the catalog before the run is added
        added = add_run(copy, runs[0], ADDED_RUN)
        grown, grown_s, grown_cpu_s = _timed_build(copy, full=False)
        if grown.full or grown.added != added:
            raise AssertionError(f"the catalog did not grow by {added} episodes: {grown}")
        _, full_s, full_cpu_s = _timed_build(copy, full=True)
    return [
        figure("catalog_rebuild_incremental_vs_full", grown_cpu_s, "s", full_cpu_s, "<= 0.1"),
        figure("catalog_rebuild_incremental_vs_full_wall", grown_s, "s", full_s, "-"),
    ]


def parser() -> argparse.ArgumentParser:
    """The argument parser of `python -m bench.catalog` (`main` runs what it parses)."""
    parser = argparse.ArgumentParser(prog="python -m bench.catalog", description=__doc__)
    parser.add_argument("--lake", help="lake root (default: $RINGLAKE_LAKE or data/lake)")
    parser.add_argument("--record", action="store_true", help="merge into reports/bench.json")
    return parser


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    figures = growth_figures(lake_root(args.lake))
    print_figures(figures)
    if args.record:
        record_figures(figures)


if __name__ == "__main__":
    main()
