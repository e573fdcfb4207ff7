-- twins: the one definition of which episodes are compared with which. Two episodes of one
-- scenario are twins when they share a seed (it draws the vehicles and seeds SUMO, so they start
-- alike and differ only in what drives the AVs, where their runs' `ring`, `vehicles` and `sim`
-- agree; `run_compare`'s `same_ring`): per episode of a phase but train (baseline, eval, keep,
-- random, seek), each episode on its seed of another phase of its run, or of any such phase of
-- another run (`twin_run`). Within a run (`twin_run = run`, the filter every pairing of one run
-- adds): `twin_phase` 'baseline' is an eval episode's no-control twin (`pareto_windows`,
-- `spatial_org_gain`), and the comparators' episodes on its seed are the ones `policy_check` and
-- `policy_gain_split` pair it with; collected lakes number them alike (`test_twins_share_seed`
-- checks it). Across runs, `run_compare` pairs any two runs' arms on the seeds they share.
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
        t.run as twin_run,
        t.phase as twin_phase,
        t.episode as twin_episode
    from seeded as e
    inner join seeded as t
        on
            t.scenario = e.scenario
            and t.seed = e.seed
            and (t.run != e.run or t.phase != e.phase)
)

select * from final
