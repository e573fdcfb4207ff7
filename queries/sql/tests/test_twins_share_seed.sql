-- test_twins_share_seed: data test (must return no rows): eval, keep and random episodes without a
-- baseline twin (same run, scenario and episode number) of the same seed, which `pareto` and
-- `spatial_org_gain` pair eval with (and `policy_check` compares the three on).
create or replace macro test_twins_share_seed() as table
with final as (
    select
        ev.run,
        ev.phase,
        ev.scenario,
        ev.episode,
        ev.seed,
        bl.seed as baseline_seed
    from episodes as ev
    left join episodes as bl
        on
            bl.run = ev.run
            and bl.phase = 'baseline'
            and bl.scenario = ev.scenario
            and bl.episode = ev.episode
    where ev.phase in ('eval', 'keep', 'random', 'seek') and bl.seed is distinct from ev.seed
)

select * from final
