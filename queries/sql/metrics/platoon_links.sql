-- platoon_links: the platoon counts of the steps with links (`platoon_links_from_stats`, whose
-- file says what they mean), at any parameters. At the defaults, the baseline and eval rows come
-- from `platoon_links_defaults`, computed once when the catalog is built (queries/install.py,
-- DEFAULTS); the train rows and other parameters from `platoon_links_from_stats`. The second
-- branch keeps exactly what the table leaves out: a caller's `phase = 'eval'` contradicts its
-- `phase = 'train'`, so the planner drops it and an eval query reads no train file (a `phase in
-- (...)` reaches the steps scan too, but not every join inside: prefer equalities).
create or replace macro platoon_links(h_s := 1.0, d0_m := 1.0, net_of_min_gap := true) as table
select * from platoon_links_defaults
where h_s = 1.0 and d0_m = 1.0 and net_of_min_gap
union all
select * from platoon_links_from_stats(h_s := h_s, d0_m := d0_m, net_of_min_gap := net_of_min_gap)
where not (h_s = 1.0 and d0_m = 1.0 and net_of_min_gap) or phase = 'train'
