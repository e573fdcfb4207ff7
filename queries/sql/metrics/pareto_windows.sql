-- pareto_windows: the stretches of simulated time in which `pareto` (and `fleet_pareto`)
-- compare each eval episode with its no-control baseline twin (`twins`: same seed):
-- two rows per eval episode that has a twin, one per phase (`episode` its own number in that
-- phase, `eval_episode` the pair's eval episode). The eval row's window [start_s, end_s) is
-- the eval episode's equilibrium window (`equilibrium`, cut at the episode's end); the twin's
-- is the same window when twin_window = 'eval' (the default: a paired comparison over the same
-- stretch, defined even when the baseline never settles), or its own when twin_window = 'own'.
-- A window is null where its episode never settles; `sampled` says whether both are not.
create or replace macro pareto_windows(
    twin_window := parameter_defaults().twin_window,
    speed_tol := parameter_defaults().speed_tol,
    spacing_tol := parameter_defaults().spacing_tol,
    hold_s := parameter_defaults().hold_s,
    window_s := parameter_defaults().window_s
) as table
with settled_eval as (
    -- each phase its own reference to equilibrium, so that each computes its phase only
    select *
    from equilibrium(
        speed_tol := speed_tol,
        spacing_tol := spacing_tol,
        hold_s := hold_s,
        window_s := window_s
    )
    where phase = 'eval'
),

settled_baseline as (
    select *
    from equilibrium(
        speed_tol := speed_tol,
        spacing_tol := spacing_tol,
        hold_s := hold_s,
        window_s := window_s
    )
    where phase = 'baseline'
),

baseline_twins as (
    select
        run,
        scenario,
        episode,
        twin_episode
    from twins
    where phase = 'eval' and twin_run = run and twin_phase = 'baseline'
),

pairs as (
    select
        w.run,
        w.scenario,
        w.episode,
        w.twin_episode,
        q.window_start_s as eval_start_s,
        q.window_end_s as eval_end_s,
        case when twin_window = 'own' then b.window_start_s else q.window_start_s end
            as twin_start_s,
        case when twin_window = 'own' then b.window_end_s else q.window_end_s end
            as twin_end_s
    from baseline_twins as w
    left join settled_eval as q
        on q.run = w.run and q.scenario = w.scenario and q.episode = w.episode
    left join settled_baseline as b
        on b.run = w.run and b.scenario = w.scenario and b.episode = w.twin_episode
),

final as (
    select
        run,
        'eval' as phase,
        scenario,
        episode,
        episode as eval_episode,
        eval_start_s as start_s,
        eval_end_s as end_s,
        eval_start_s is not null and twin_start_s is not null as sampled
    from pairs
    union all
    select
        run,
        'baseline' as phase,
        scenario,
        twin_episode as episode,
        episode as eval_episode,
        twin_start_s as start_s,
        twin_end_s as end_s,
        eval_start_s is not null and twin_start_s is not null as sampled
    from pairs
)

select * from final
