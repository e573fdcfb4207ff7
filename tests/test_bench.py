"""`make bench`'s lake part runs: an episode's commits on a real Delta log, timed."""

from __future__ import annotations

import math

from bench.lake import commit_figures


def test_bench_lake_commits_episodes_of_every_column_type() -> None:
    by_name = {f["name"]: f for f in commit_figures(episodes=2)}
    commit, publish = by_name["lake_commit_ms"], by_name["lake_episode_publish_ms"]
    assert math.isfinite(commit["value"]) and commit["value"] > 0
    assert commit["reference"] == publish["value"] and publish["reference"] == commit["value"]
