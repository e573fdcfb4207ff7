"""The paper's comparisons of the DRL results with the bargaining game, fed by query results.

`model`: the game itself; `data`: what the comparisons read from the lake's relations
(`benchmark_cells`, `single_class_fd`, `cell_gains`, `step_gains`, `pareto`); `fit`: the density
grid and the λ fit; `compare`: the first- and second-order comparisons, fundamental diagrams, the
segregation bound, the surplus regression and the IDM check; `headline`: everything at once
(`benchmark`) and the headline figures. The pure parts take arrays and DataFrames, so they are
tested on planted data.

Choices where the paper is silent (also in the closing note of issue 5):

- Data: Edie cells (250 m × 8 s) of the eval (DRL) and baseline phases that start at or after the
  run's loading period `sim.loading_s` (`window="loaded"`); `window="equilibrium"` keeps only
  cells inside each episode's equilibrium window instead (episodes that never settle drop out).
- Density pairs: each cell's class densities rounded half up to whole veh/mile/lane; ū_i is the
  plain mean of the cells' class speeds (ttd/tts) at a pair; the λ fit, like the paper's sum,
  uses the pairs with both densities ≥ 1; w = (0.5, 0.5), which reproduces the paper's weighted
  MAE as the mean of the two class MAEs.
- Simulated flows on the grid are density × mean speed, as the paper computes them.
- Maximum flow on a fundamental diagram: the largest mean flow over 1 veh/mile/lane density
  bins holding at least `min_cells` cells (robust to single noisy cells); the plain largest cell
  flow is reported beside it.
- Segregation bound: each class's fundamental diagram from its single-class rings' cells after
  loading, in the same bins (the origin, then each bin's mean density and flow), read
  piecewise-linearly and never beyond the densest bin; perfect segregation's maximum flow over
  the ring's mean density and every split of the lanes (1 .. lanes − 1 to the AVs), less the
  share's no-control maximum flow (`max_flow` of the benchmark's baseline cells).
- Surplus against spatial organisation gain: one point per eval Edie cell: the surplus (%) at
  the cell's rounded class densities, against the mean `spatial_org_gain.gain` of the same
  episode over the cell's steps (`surplus_level="step"`: one point per eval step instead, the
  surplus at the ring's class densities, which a closed ring fixes per scenario).
"""
