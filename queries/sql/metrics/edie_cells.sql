-- edie_cells: Edie's flow, density and speed per cell (`edie_cells_from_steps`, whose file says
-- what they mean), at any parameters. At the defaults (`parameter_defaults`), the baseline and
-- eval rows come from `edie_cells_defaults`, computed once when the catalog is built
-- (queries/install.py, DEFAULTS), and only its rows whose `computed_with` are the caller's
-- parameters; the train rows and other parameters from `edie_cells_from_steps`. The second
-- branch keeps exactly what the table leaves out: a caller's `phase = 'eval'` contradicts its
-- `phase = 'train'`, so the planner drops it and an eval query reads no train file (a `phase in
-- (...)` reaches the steps scan too, but not every join inside: prefer equalities).
create or replace macro edie_cells(
    dx_m := parameter_defaults().dx_m,
    dt_s := parameter_defaults().dt_s
) as table
select * exclude (computed_with)
from edie_cells_defaults
where computed_with.dx_m = dx_m and computed_with.dt_s = dt_s
union all
select * from edie_cells_from_steps(dx_m := dx_m, dt_s := dt_s)
where not (dx_m = parameter_defaults().dx_m and dt_s = parameter_defaults().dt_s) or phase = 'train'
