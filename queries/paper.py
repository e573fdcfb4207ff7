"""The paper's values, written once: its parameters where ringlake's Python needs them, and the
headline figures `queries summary` and the report set beside ringlake's own.

(The SQL relations take the paper's parameters as macro defaults, each in its own file: cell
sizes in `edie_cells_from_steps`, platoon headways in `platoon_roles`, a1/a2 in `spatial_org`,
the equilibrium tolerances in `equilibrium`, the τ list in `pareto`.)
"""

from __future__ import annotations

LAMBDA = 0.6484  # λ*: HVs take 64.84 % of the cooperation surplus
# The λ fit's errors [mph]. The paper prints "3.50, 2.70, and 3.10" with no unit; every speed it
# states is in mph (τ = 1 % is "up to 0.15 mph", 4 % "1.5 mph"), so these are read as mph.
MAE_MPH = {"HV": 3.50, "AV": 2.70, "weighted": 3.10}
# The old name, still read by viz/report/figures_game.py (whose caption sets the values beside
# mph): the values are mph, not m/s; to go once that caption reads MAE_MPH.
MAE_MPS = MAE_MPH
# DRL minus no-control maximum flow in the simulation [veh/h/lane], per AV share [%]
MAX_FLOW_GAIN_VPH_LANE = {25: 90.0, 50: 130.0, 75: 98.0}
PARETO_MIN_TAU = {"HV": 0.01, "AV": 0.04, "both": 0.04}  # AV: implied by HV and both
SURPLUS_VS_GAIN = {"slope": 2.34, "intercept": 3.18, "p_value": 0.0, "r": 0.53}
# Lane changes per vehicle, DRL against no control (its Figure of lane-change frequency): the
# paper reports the direction and "significant differences" for both classes, no numbers.
LANE_CHANGES = {"AV": "fewer under DRL, significant", "HV": "more under DRL, significant"}
