-- edie_cells_defaults: `edie_cells_from_steps()` at its default parameters for every phase but
-- train: the Edie cells of baseline, eval and comparator episodes (the second pass over steps).
-- Computed once when the catalog is built, which is a snapshot of committed episodes, so the table
-- cannot go stale. The train rows (about 99 % of a paper-scale lake, too many to compute at every
-- build) and other parameters are computed from steps by `edie_cells`, which reads this table at
-- the defaults.
create or replace table edie_cells_defaults as
select * from edie_cells_from_steps()
where phase != 'train'
