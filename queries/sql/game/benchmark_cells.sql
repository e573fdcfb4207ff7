-- benchmark_cells: per eval or baseline Edie cell of one run, what the game benchmark compares
-- with the model: the class and all-vehicle densities [veh/mile/lane], speeds [m/s] and the
-- flow [veh/h/lane]. Cells start at or after from_s (default: the run's loading period,
-- `config.loading_s`); with window_kind = 'equilibrium' only the cells inside each episode's
-- equilibrium window are kept (episodes that never settle drop out).
create or replace macro benchmark_cells(
    of_run,
    window_kind := parameter_defaults().window_kind,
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
    select *
    from edie_cells(dx_m := dx_m, dt_s := dt_s)
    where
        run = of_run
        and phase in ('eval', 'baseline')
        and t0_s >= (select start_s from loaded)
),

windows as (
    -- one reference per phase of the cells: an equality on phase reaches every scan inside
    -- `equilibrium`, so neither computes the train phase (which it would from steps)
    select
        run,
        phase,
        scenario,
        episode,
        window_start_s,
        window_end_s
    from equilibrium()
    where run = of_run and phase = 'eval'
    union all
    select
        run,
        phase,
        scenario,
        episode,
        window_start_s,
        window_end_s
    from equilibrium()
    where run = of_run and phase = 'baseline'
),

kept as (
    select c.*
    from cells as c
    left join windows as w using (run, phase, scenario, episode)
    where
        window_kind = 'loaded'
        or (c.t0_s >= w.window_start_s and c.t0_s + dt_s <= w.window_end_s)
),

final as (
    select
        run,
        phase,
        scenario,
        cast(regexp_extract(scenario, '_av([0-9]+)$', 1) as integer) as av_percent,
        episode,
        section,
        t0_s,
        max(density_vpm_lane) filter (where cls = 'HV') as rho_hv_vpm,
        max(density_vpm_lane) filter (where cls = 'AV') as rho_av_vpm,
        max(density_vpm_lane) filter (where cls = 'ALL') as rho_vpm,
        max(speed_mps) filter (where cls = 'HV') as u_hv_mps,
        max(speed_mps) filter (where cls = 'AV') as u_av_mps,
        max(speed_mps) filter (where cls = 'ALL') as u_mps,
        max(flow_vph_lane) filter (where cls = 'ALL') as q_vph_lane
    from kept
    group by all
)

select * from final order by all
