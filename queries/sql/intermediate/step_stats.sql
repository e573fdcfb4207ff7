-- step_stats: `step_stats_from_steps` at any parameters. At the defaults (`parameter_defaults`),
-- the baseline, eval and comparator rows come from `step_stats_defaults`, computed once when the
-- catalog is built (the one pass over steps the per-step metrics share; queries/install.py,
-- DEFAULTS), and only its rows whose `computed_with` are the caller's parameters; the train
-- rows and other parameters from steps. The second branch keeps exactly what the table leaves
-- out: a caller's `phase = 'eval'` contradicts its `phase = 'train'`, so the planner drops it and
-- an eval query reads no train file (prefer equalities to `phase in (...)`).
create or replace macro step_stats(
    h_s := parameter_defaults().h_s,
    d0_m := parameter_defaults().d0_m,
    net_of_min_gap := parameter_defaults().net_of_min_gap,
    cells := parameter_defaults().cells
) as table
select * exclude (computed_with)
from step_stats_defaults
where
    computed_with.h_s = h_s
    and computed_with.d0_m = d0_m
    and computed_with.net_of_min_gap = net_of_min_gap
    and computed_with.cells = cells
union all
select *
from step_stats_from_steps(h_s := h_s, d0_m := d0_m, net_of_min_gap := net_of_min_gap, cells := cells)
where
    not (
        h_s = parameter_defaults().h_s
        and d0_m = parameter_defaults().d0_m
        and net_of_min_gap = parameter_defaults().net_of_min_gap
        and cells = parameter_defaults().cells
    )
    or phase = 'train'
