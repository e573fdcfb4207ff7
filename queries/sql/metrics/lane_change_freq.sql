-- lane_change_freq: lane changes per vehicle per episode (`lane_change_freq_from_stats`, whose
-- file says what they mean), at any parameters. At the defaults, the baseline and eval rows come
-- from `lane_change_freq_defaults`, computed once when the catalog is built (queries/install.py,
-- DEFAULTS); the train rows and other parameters from `lane_change_freq_from_stats`. The second
-- branch keeps exactly what the table leaves out: a caller's `phase = 'eval'` contradicts its
-- `phase = 'train'`, so the planner drops it and an eval query reads no train file (a `phase in
-- (...)` reaches the steps scan too, but not every join inside: prefer equalities).
create or replace macro lane_change_freq(from_s := null) as table
select * from lane_change_freq_defaults
where from_s is null
union all
select * from lane_change_freq_from_stats(from_s := from_s)
where from_s is not null or phase = 'train'
