-- cell_gains: per eval episode of one run and Edie interval (dt_s), the mean spatial organisation
-- gain (`spatial_org_gain`) over the interval's steps, from from_s on (default: the run's loading
-- period, `config.loading_s`); the game benchmark regresses the surplus on it.
create or replace macro cell_gains(
    of_run,
    dt_s := parameter_defaults().dt_s,
    from_s := null
) as table
with gains as (
    select
        g.run,
        g.scenario,
        g.episode,
        floor((g.t - e.step_s / 2) / dt_s) * dt_s as t0_s,
        g.gain
    from spatial_org_gain() as g
    inner join episode_records as e using (run, phase, scenario, episode)
    inner join config as c using (run)
    where g.run = of_run and g.t >= coalesce(from_s, c.loading_s)
),

final as (
    select
        run,
        scenario,
        episode,
        t0_s,
        avg(gain) as gain,
        count(*) as n_steps
    from gains
    group by all
)

select * from final order by all
