"""Issue 11, before and after, in CPU time (process_time, so other work's load does not count):
`build_states` (one stable sort) against the all-pairs version it replaced
(`tests/test_actors.py::all_pairs_states`) on a d70_av75 state (130 vehicles, 98 AVs), and one
TD update with Adam's foreach implementation against its per-tensor loop (paper network, batch
64; bit-identical weights, but no gain measurable under load: 2.9-4.6 ms against 3.4-4.4 ms, so
not adopted). Run from the repository: `nice -n 19 .venv/bin/python docs/experiments/issue11_parts.py`."""

import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from test_actors import all_pairs_states  # noqa: E402

from collect.dqn import Learner, ReplayBuffer, build_states, update  # noqa: E402
from collect.profile import load_profile  # noqa: E402
from collect.sim import RingSim  # noqa: E402


def best_ms(f, calls: int, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        t = time.process_time()
        for _ in range(calls):
            f()
        times.append((time.process_time() - t) / calls * 1e3)
    return min(times)


paper = load_profile("paper")
torch.set_num_threads(1)
with RingSim(paper, "d70_av75", 300.0, controlled=True) as sim:
    state = sim.reset(7)
    for _ in range(150):
        state = sim.step(None)
    args = (state, sim.agents, paper.dqn, paper.ring.lanes, paper.ring.length_m)
    before = best_ms(lambda: all_pairs_states(*args), 200)
    after = best_ms(lambda: build_states(*args), 200)
print(f"build_states: all pairs {before:.3f} ms, one sort {after:.3f} ms: {before / after:.2f}x")

cfg, data, n = paper.dqn, np.random.default_rng(0), 20_000
buffer = ReplayBuffer(n, cfg.state_size)
s = data.random((2, n, cfg.state_size), dtype=np.float32)
buffer.add(s[0], data.integers(0, 3, n), data.random(n), s[1], np.ones((n, 3), bool))
ms = {}
for foreach in (False, True):
    learner = Learner.new(cfg, 5)
    learner.optimizer = torch.optim.Adam(learner.online.parameters(), foreach=foreach)
    rng = np.random.default_rng(1)
    ms[foreach] = best_ms(lambda: update(learner, buffer, cfg, rng), 100, 3)
print(f"update: Adam loop {ms[False]:.3f} ms, foreach {ms[True]:.3f} ms: "
      f"{ms[False] / ms[True]:.2f}x")
