-- dispersion: per time step, how uniform the ring's traffic is: the standard deviation of
-- speeds and of spacings after standardising each to mean 1 over all vehicles at that step
-- (i.e. std / mean, the coefficient of variation; population std, since the step's vehicles
-- are the whole ring). The spacing is front bumper to front bumper (the gap plus the leader's
-- length); vehicles alone in their lane have none. Read by `equilibrium`.
create or replace macro dispersion() as table
with spacings as (
    select
        s.run,
        s.phase,
        s.scenario,
        s.episode,
        s.t,
        cast(s.speed_mps as double) as speed_mps,
        s.gap_m + c.veh_length_m as spacing_m
    from steps as s
    inner join config as c using (run)
),

final as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        count(*) as n_vehicles,
        avg(speed_mps) as speed_mean_mps,
        stddev_pop(speed_mps) / nullif(avg(speed_mps), 0) as speed_sd,
        avg(spacing_m) as spacing_mean_m,
        stddev_pop(spacing_m) / nullif(avg(spacing_m), 0) as spacing_sd
    from spacings
    group by all
)

select * from final
