-- step_gains: per eval episode of one run and step from from_s on (default: the run's loading
-- period, `config.loading_s`), the spatial organisation gain (`spatial_org_gain`) beside the
-- ring's class densities [veh/mile/lane] (fixed per episode on a closed ring).
create or replace macro step_gains(of_run, from_s := null) as table
with gains as (
    select
        g.run,
        g.scenario,
        g.episode,
        g.t,
        g.gain
    from spatial_org_gain() as g
    inner join config as c using (run)
    where g.run = of_run and g.t >= coalesce(from_s, c.loading_s)
),

densities as (
    select
        e.run,
        e.scenario,
        e.episode,
        (e.n_vehicles - e.n_av) / (c.lanes * c.ring_m) * u.metres_per_mile as rho_hv_vpm,
        e.n_av / (c.lanes * c.ring_m) * u.metres_per_mile as rho_av_vpm
    from episode_records as e
    inner join config as c using (run)
    cross join units as u
    where e.run = of_run and e.phase = 'eval'
),

final as (
    select
        g.run,
        g.scenario,
        g.episode,
        g.t,
        d.rho_hv_vpm,
        d.rho_av_vpm,
        g.gain
    from gains as g
    inner join densities as d using (run, scenario, episode)
)

select * from final order by all
