-- hellinger: the AV/HV Hellinger distances per step (`hellinger_from_stats`, whose file says what
-- they mean), at any parameters. At the defaults, the baseline and eval rows come from
-- `hellinger_defaults`, computed once when the catalog is built (queries/install.py, DEFAULTS);
-- the train rows and other parameters from `hellinger_from_stats`. The second branch keeps exactly
-- what the table leaves out: a caller's `phase = 'eval'` contradicts its `phase = 'train'`, so the
-- planner drops it and an eval query reads no train file (a `phase in (...)` reaches the steps
-- scan too, but not every join inside: prefer equalities).
create or replace macro hellinger(cells := 10) as table
select * from hellinger_defaults
where cells = 10
union all
select * from hellinger_from_stats(cells := cells)
where not (cells = 10) or phase = 'train'
