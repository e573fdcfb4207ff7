-- spatial_org_gain_summary: per run and time step from from_s on (default: the run's loading
-- period `config.loading_s`, which the paper drops), the mean and standard deviation across scenarios of the spatial
-- organisation gain, each scenario first averaged over its eval episodes.
create or replace macro spatial_org_gain_summary(
    from_s := null,
    a1 := parameter_defaults().a1,
    a2 := parameter_defaults().a2,
    h_s := parameter_defaults().h_s,
    d0_m := parameter_defaults().d0_m,
    net_of_min_gap := parameter_defaults().net_of_min_gap,
    cells := parameter_defaults().cells
) as table
with per_scenario as (
    select
        g.run,
        g.phase,
        g.scenario,
        g.t,
        -- float means as ordered lists: the rows come in the order DuckDB's threads deliver them
        list_avg(list(g.gain order by g.episode)) as gain,
        count(*) as n_episodes
    from spatial_org_gain(
        a1 := a1, a2 := a2, h_s := h_s, d0_m := d0_m, net_of_min_gap := net_of_min_gap, cells := cells
    ) as g
    inner join config as c using (run)
    where g.t >= coalesce(from_s, c.loading_s)
    group by all
),

final as (
    select
        run,
        phase,
        t,
        count(*) as n_scenarios,
        sum(n_episodes) as n_episodes,
        list_avg(list(gain order by scenario)) as gain_mean,
        list_stddev_samp(list(gain order by scenario)) as gain_std
    from per_scenario
    group by all
)

select * from final
