-- step_stats_defaults: `step_stats_from_steps()` at its default parameters (`parameter_defaults`)
-- for every phase but train: every per-step value of baseline, eval and comparator episodes (one
-- pass over steps; `step_counts`, `platoon_links`, `hellinger`, `policy_check` and
-- `lane_change_freq` read it), each row with the parameters it was computed with
-- (`computed_with`), which `step_stats` compares with its caller's. Computed once when the
-- catalog is built, which is a snapshot of committed episodes, so the table cannot go stale. The
-- train rows (about 99 % of a paper-scale lake, too many to compute at every build) and other
-- parameters are computed from steps by `step_stats`, which reads this table at the defaults.
create or replace table step_stats_defaults as
select
    *,
    {
        'h_s': parameter_defaults().h_s,
        'd0_m': parameter_defaults().d0_m,
        'net_of_min_gap': parameter_defaults().net_of_min_gap,
        'cells': parameter_defaults().cells
    } as computed_with
from step_stats_from_steps()
where phase != 'train'
