"""Whether DRL control changes lane-change frequency: the paper's "significant differences".

The samples are lane changes per vehicle per episode after the loading period
(`lane_change_freq`), eval (DRL) against baseline (no control), and as well against the
comparators keep and random on the same seeds (`against`). They are small counts with many
ties and no reason to be normal, so the test is the two-sided Mann-Whitney U test (tie-corrected
normal approximation), per class (AV, HV and ALL) within each scenario and pooled over the
run's scenarios (scenario "ALL"; eval and baseline pool the same scenario mix). Vehicles of one
episode interact, so the samples are not strictly independent; the p-values are as indicative as
the paper's.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import duckdb
import numpy as np
from scipy import stats

from queries.relations import fetch

ALPHA = 0.05


def mann_whitney(eval_counts: np.ndarray, baseline_counts: np.ndarray) -> tuple[float, float]:
    """(U of the eval sample, two-sided p); p = 1 when both samples are one repeated value."""
    pooled = np.concatenate([eval_counts, baseline_counts])
    if np.all(pooled == pooled[0]):
        return len(eval_counts) * len(baseline_counts) / 2, 1.0
    result = stats.mannwhitneyu(
        eval_counts, baseline_counts, alternative="two-sided", method="asymptotic"
    )
    return float(result.statistic), float(result.pvalue)


AGAINST = ("baseline", "keep", "random", "seek")  # the phases eval (DRL) can be tested against


def lane_change_significance(
    con: duckdb.DuckDBPyConnection,
    from_s: float | None = None,
    alpha: float = ALPHA,
    against: str = "baseline",
) -> list[dict[str, Any]]:
    """One record per (run, scenario, cls) with both eval and the phase `against` (baseline, as
    the paper, or a comparator, keep or random): sizes `n_eval`, `n_<against>`, means
    `mean_eval`, `mean_<against>`, U, p, significant.

    Lane changes count from `from_s` on (default: each run's loading period, `sim.loading_s`)."""
    if against not in AGAINST:
        raise ValueError(f"against = {against!r}: must be one of {', '.join(AGAINST)}")
    freq = fetch(con, "lane_change_freq", from_s=from_s).to_pydict()
    samples: dict[tuple[str, str, str, str], list[int]] = defaultdict(list)
    for run, phase, scenario, cls, n in zip(
        freq["run"], freq["phase"], freq["scenario"], freq["cls"], freq["lane_changes"], strict=True
    ):
        if phase in ("eval", against):
            samples[(run, scenario, cls, phase)].append(n)
    # pooled over the scenarios with both phases only (not, e.g., baseline-only IDM rings)
    paired = {
        (run, scenario)
        for run, scenario, _, phase in samples
        if phase == "eval" and any(k[:2] == (run, scenario) and k[3] == against for k in samples)
    }
    for (run, scenario, cls, phase), values in list(samples.items()):
        if (run, scenario) in paired:
            for s, c in ((scenario, "ALL"), ("ALL", cls), ("ALL", "ALL")):
                samples[(run, s, c, phase)].extend(values)
    records = []
    for run, scenario, cls in sorted({key[:3] for key in samples}):
        ev = np.asarray(samples.get((run, scenario, cls, "eval"), []), dtype=float)
        bl = np.asarray(samples.get((run, scenario, cls, against), []), dtype=float)
        if len(ev) == 0 or len(bl) == 0:
            continue
        u, p = mann_whitney(ev, bl)
        records.append(
            {
                "run": run,
                "scenario": scenario,
                "cls": cls,
                "n_eval": len(ev),
                "against": against,
                f"n_{against}": len(bl),
                "mean_eval": float(ev.mean()),
                f"mean_{against}": float(bl.mean()),
                "u": u,
                "p_value": p,
                "significant": p < alpha,
            }
        )
    return records
