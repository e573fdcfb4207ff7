"""`bench.metrics`: the suite's CPU-time figures beside the wall-time ones, on the smoke lake."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.metrics import bench_metrics


def test_bench_metrics_cpu_figures(smoke_lake: Path) -> None:
    by_name = {f["name"]: f for f in bench_metrics(smoke_lake, repeats=1)}
    cpu = by_name["metrics_cpu_vs_scan"]
    assert cpu["reference"] > 0
    assert cpu["ratio"] == pytest.approx(cpu["value"] / cpu["reference"])
    # the suite is the catalog's build plus every relation's query: at least the build
    build = by_name["metrics_materialise_cpu_vs_scan"]
    assert cpu["value"] >= build["value"] > 0
    assert build["reference"] == cpu["reference"]
    # the floor's reference: one group by into step_stats's groups, in CPU time against the scan
    floor = by_name["metrics_one_groupby_cpu_vs_scan"]
    assert floor["value"] > 0 and floor["reference"] == cpu["reference"]
    assert floor["ratio"] == pytest.approx(floor["value"] / floor["reference"])
