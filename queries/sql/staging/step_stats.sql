-- step_stats: `step_stats_from_steps` at any parameters. At the defaults, the baseline, eval and
-- comparator rows come from `step_stats_defaults`, computed once when the catalog is built (the
-- one pass over steps the per-step metrics share; queries/install.py, DEFAULTS); the train rows
-- and other parameters from steps. The second branch keeps exactly what the table leaves out: a
-- caller's `phase = 'eval'` contradicts its `phase = 'train'`, so the planner drops it and an eval
-- query reads no train file (prefer equalities to `phase in (...)`).
create or replace macro step_stats(
    h_s := 1.0,
    d0_m := 1.0,
    net_of_min_gap := true,
    cells := 10
) as table
select * from step_stats_defaults
where h_s = 1.0 and d0_m = 1.0 and net_of_min_gap and cells = 10
union all
select *
from step_stats_from_steps(h_s := h_s, d0_m := d0_m, net_of_min_gap := net_of_min_gap, cells := cells)
where not (h_s = 1.0 and d0_m = 1.0 and net_of_min_gap and cells = 10) or phase = 'train'
