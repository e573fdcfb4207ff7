-- twins: the one definition of which episodes are compared with which. Two episodes of one run
-- and scenario are twins when they share a seed (it draws the vehicles and seeds SUMO, so they
-- start alike and differ only in what drives the AVs): per episode of a controlled or comparator
-- phase (eval, keep, random, seek), each episode of another phase but train on its seed:
-- `twin_phase` 'baseline' is its no-control twin (`pareto_windows`, `spatial_org_gain`), and the
-- comparators' episodes on the same seed are the ones `policy_check` and `policy_gain_split`
-- pair it with. Collected lakes number twins alike (`test_twins_share_seed` checks it).
create or replace view twins as
with seeded as (
    select
        run,
        phase,
        scenario,
        episode,
        seed
    from episode_records
    where phase != 'train'
),

final as (
    select
        e.run,
        e.phase,
        e.scenario,
        e.episode,
        e.seed,
        t.phase as twin_phase,
        t.episode as twin_episode
    from seeded as e
    inner join seeded as t
        on
            t.run = e.run
            and t.scenario = e.scenario
            and t.seed = e.seed
            and t.phase != e.phase
    where e.phase != 'baseline'
)

select * from final
