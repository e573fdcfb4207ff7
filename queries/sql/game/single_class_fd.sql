-- single_class_fd: the fundamental-diagram points of one run's single-class rings: per Edie
-- cell (all vehicles, class ALL) of each baseline episode of a scenario of AV share 0 % (`cls`
-- HV) or 100 % (`cls` AV), the `[idm] scenarios`, from from_s on (default: the run's loading
-- period, `config.loading_s`): density [veh/mile/lane], flow [veh/h/lane] and speed [m/s]. The
-- segregation bound of the game benchmark reads them (queries/game/compare.py).
create or replace macro single_class_fd(
    of_run,
    dx_m := parameter_defaults().dx_m,
    dt_s := parameter_defaults().dt_s,
    from_s := null
) as table
with loaded as (
    select coalesce(from_s, c.loading_s) as start_s
    from config as c
    where c.run = of_run
),

cells as (
    -- an equality on phase reaches the scans inside edie_cells (its defaults table)
    select
        run,
        scenario,
        cast(regexp_extract(scenario, '_av([0-9]+)$', 1) as integer) as av_percent,
        episode,
        section,
        t0_s,
        density_vpm_lane,
        flow_vph_lane,
        speed_mps
    from edie_cells(dx_m := dx_m, dt_s := dt_s)
    where
        run = of_run
        and phase = 'baseline'
        and cls = 'ALL'
        and t0_s >= (select start_s from loaded)
),

final as (
    select
        run,
        case av_percent when 100 then 'AV' else 'HV' end as cls,
        scenario,
        episode,
        section,
        t0_s,
        density_vpm_lane,
        flow_vph_lane,
        speed_mps
    from cells
    where av_percent in (0, 100)
)

select * from final order by all
