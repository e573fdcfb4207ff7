"""The trained network's action values over one evaluation episode (evaluation seed 0).

    python docs/experiments/qprobe.py SCENARIO EPSILON [PROFILE RUN LAKE]

Plays the run's final checkpoint of SCENARIO epsilon-greedily (EPSILON 0: the greedy `eval`
policy) on evaluation seed 0, writing nothing, and prints the episode's total AV reward, the mean
Q per action, how often a change was possible and chosen, and the spread of Q(change) - Q(keep)
where that change was possible. Defaults: profile and run `repro`, lake data/lake."""
import sys
from pathlib import Path
import numpy as np, torch
from collect.profile import load_profile
from collect.dqn import Learner, epsilon_greedy
from collect.checkpoint import final_checkpoint
from collect.seeds import network_seed, eval_seed
from collect.train import play_evaluation

scen = sys.argv[1]; eps = float(sys.argv[2]); prof = sys.argv[3] if len(sys.argv) > 3 else "repro"; run = sys.argv[4] if len(sys.argv) > 4 else "repro"
p = load_profile(prof)
lake = Path(sys.argv[5]) if len(sys.argv) > 5 else Path("data/lake")
L = Learner.new(p.dqn, network_seed(p, scen))
final_checkpoint(lake, run, scen, p.train.episodes, L)
qs, chg, poss = [], [], []
def act(obs, mask, rng):
    with torch.no_grad():
        q = L.online(torch.from_numpy(obs)).numpy()
    a = epsilon_greedy(L.online, obs, mask, eps, rng)
    qs.append(q.copy()); chg.append(a != 0); poss.append(mask.copy())
    return a
sim, rows, tot = play_evaluation(p, scen, 0, eval_seed(p, 0), act, lambda b: None)
q = np.stack(qs)  # [T, m, 3]
print(scen, "eps", eps, "total reward", round(tot))
print("mean Q(keep)", q[:, :, 0].mean().round(2), "Q(left)", q[:, :, 1].mean().round(2), "Q(right)", q[:, :, 2].mean().round(2))
M = np.stack(poss); P = M[:, :, 1:].any(2); C = np.stack(chg)
print("possible share", P.mean().round(3), "changes chosen", C.sum(), "share of possible", (C.sum() / max(P.sum(), 1)).round(3))
gap = np.where(M[:, :, 1:], q[:, :, 1:], -np.inf).max(2) - q[:, :, 0]
for a, nm in ((1, 'left'), (2, 'right')):
    g = (q[:, :, a] - q[:, :, 0])[M[:, :, a]]
    print(nm, 'possible', M[:, :, a].mean().round(3), 'gap q10/50/90', np.percentile(g, [10, 50, 90]).round(3) if len(g) else None)
print("gap (best change - keep) where possible: mean", gap[P].mean().round(3), "q10/50/90", np.percentile(gap[P], [10, 50, 90]).round(3))
