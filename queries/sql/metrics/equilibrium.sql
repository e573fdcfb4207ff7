-- equilibrium: per episode, the time the paper's equilibrium (NE) criteria are first met and
-- then held, and the window after it that later analyses sample (`pareto`).
--
-- At each step from from_s on (default: after the run's loading period, `config.loading_s`),
-- the criteria hold when the standardised speeds' standard deviation is below speed_tol and the
-- standardised spacings' below spacing_tol (see `dispersion`). eq_t_s is the first step of the first unbroken run of
-- such steps lasting at least hold_s; null when the episode never has one. The window is
-- [eq_t_s, eq_t_s + window_s); window_complete says whether the episode lasts that long.
-- (The paper writes the tolerances in m/s and m, but after standardising they are pure numbers.)
create or replace macro equilibrium(
    speed_tol := parameter_defaults().speed_tol,
    spacing_tol := parameter_defaults().spacing_tol,
    hold_s := parameter_defaults().hold_s,
    window_s := parameter_defaults().window_s,
    from_s := null
) as table
with met as (
    select
        d.run,
        d.phase,
        d.scenario,
        d.episode,
        d.t,
        e.step_s
    from dispersion() as d
    inner join episode_records as e using (run, phase, scenario, episode)
    inner join config as c using (run)
    where
        d.t >= coalesce(from_s, c.loading_s)
        and d.speed_sd < speed_tol
        and d.spacing_sd < spacing_tol
),

numbered as (
    -- consecutive steps share (step number - rank): gaps and islands
    select
        *,
        round(t / step_s) - row_number() over (
            partition by run, phase, scenario, episode order by t
        ) as island
    from met
),

islands as (
    select
        run,
        phase,
        scenario,
        episode,
        min(t) as start_s,
        count(*) * any_value(step_s) as held_s
    from numbered
    group by run, phase, scenario, episode, island
),

first_held as (
    select
        run,
        phase,
        scenario,
        episode,
        min(start_s) as eq_t_s,
        arg_min(held_s, start_s) as held_s
    from islands
    where held_s >= hold_s
    group by all
),

final as (
    select
        e.run,
        e.phase,
        e.scenario,
        e.episode,
        cast(f.eq_t_s as double) as eq_t_s,
        cast(f.held_s as double) as held_s,
        cast(f.eq_t_s as double) as window_start_s,
        cast(f.eq_t_s + window_s as double) as window_end_s,
        f.eq_t_s + window_s <= e.sim_s + e.step_s / 2 as window_complete
    from episode_records as e
    left join first_held as f using (run, phase, scenario, episode)
)

select * from final
