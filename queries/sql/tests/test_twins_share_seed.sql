-- test_twins_share_seed: data test (must return no rows): eval, keep, random and seek episodes
-- without a baseline twin (`twins`: same run, scenario and seed) or whose twin has another episode
-- number, which `pareto` and `spatial_org_gain` pair eval with (and `policy_check` compares the
-- comparators on).
create or replace macro test_twins_share_seed() as table
with baseline_twins as (
    select
        run,
        phase,
        scenario,
        episode,
        twin_episode
    from twins
    where twin_run = run and twin_phase = 'baseline'
),

final as (
    select
        e.run,
        e.phase,
        e.scenario,
        e.episode,
        e.seed,
        t.twin_episode
    from episode_records as e
    left join baseline_twins as t using (run, phase, scenario, episode)
    where e.phase in ('eval', 'keep', 'random', 'seek') and t.twin_episode is distinct from e.episode
)

select * from final
