-- lane_change_freq_defaults: `lane_change_freq_from_stats()` at its default parameters for every
-- phase but train: the lane changes per vehicle of baseline, eval and comparator episodes (from
-- `step_stats_defaults` and the vehicles; no pass over steps). Computed once when the catalog is
-- built, which is a snapshot of committed episodes, so the table cannot go stale. The train rows
-- (about 99 % of a paper-scale lake, too many to compute at every build) and other parameters are
-- computed from steps by `lane_change_freq`, which reads this table at the defaults.
create or replace table lane_change_freq_defaults as
select * from lane_change_freq_from_stats()
where phase != 'train'
