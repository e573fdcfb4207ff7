-- step_counts: `step_counts_from_stats` for every phase, read by `dispersion`, `platoons` (the
-- AV counts) and `pareto` (class mean speeds over windows) instead of scanning steps again. The
-- baseline and eval rows come from `step_counts_defaults`, computed once when the catalog is
-- built (queries/install.py, DEFAULTS); the train rows from `step_stats`, i.e. from steps. The
-- second branch keeps exactly what the table leaves out; a caller's `phase = 'eval'`
-- contradicts its `phase = 'train'`, so the planner drops it and reads no train file.
create or replace view step_counts as
select * from step_counts_defaults
union all
select * from step_counts_from_stats()
where phase = 'train'
