-- edie_cells_defaults: `edie_cells_from_steps()` at its default parameters (`parameter_defaults`)
-- for every phase but train: the Edie cells of baseline, eval and comparator episodes (the second
-- pass over steps), each row with the parameters it was computed with (`computed_with`), which
-- `edie_cells` compares with its caller's. Computed once when the catalog is built, which is a
-- snapshot of committed episodes, so the table cannot go stale. The train rows (about 99 % of a
-- paper-scale lake, too many to compute at every build) and other parameters are computed from
-- steps by `edie_cells`, which reads this table at the defaults.
create or replace table edie_cells_defaults as
select
    *,
    {'dx_m': parameter_defaults().dx_m, 'dt_s': parameter_defaults().dt_s} as computed_with
from edie_cells_from_steps()
where phase != 'train'
