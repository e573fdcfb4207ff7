-- policy_gain_split: per run and scenario, where the trained DQN's gain or loss against a
-- comparator (`against`: 'keep' by default, or 'random') comes from. Each AV of an eval
-- episode is paired with the same vehicle (same `veh`) in the comparator's episode on the same
-- seed (`twins`; the seed draws the vehicles), and the AVs split by whether the
-- DQN made them change lane at t >= from_s (default: the run's `sim.loading_s`, from `config`):
-- `moved` true for those that changed lane at least once. Per group: `vehicle_episodes` (AV x
-- episode pairs), `avs_per_episode`, `lane_changes_per_av` (under the DQN), `speed_diff_mps`
-- (mean over the group's pairs of the vehicle's mean speed under the DQN minus under the
-- comparator, m/s) and `reward_diff_per_episode` (the group's reward under the DQN minus under
-- the comparator, summed over its AVs and averaged over the episodes; the two groups add up to
-- `policy_check`'s `keep_diff` or `random_diff`). Movers that gain while the others lose more is
-- a self-interested policy whose lane changes pay off for the AVs that make them and cost the
-- other AVs more. Without the comparator's twin episodes the groups are still given, with null
-- differences. (`per_vehicle` is materialised: both sides of the pairing read it once.) The
-- pairing is per vehicle, which the per-step relations (`step_stats`) sum away: `per_vehicle`
-- aggregates the per-row speeds, rewards and lane changes of `step_features`.
create or replace macro policy_gain_split(
    against := parameter_defaults().against,
    from_s := null
) as table
with per_vehicle as materialized (
    select
        s.run,
        s.phase,
        s.scenario,
        s.episode,
        s.veh,
        avg(s.speed_mps) as speed_mps,
        sum(s.reward) as reward,
        count(*) filter (where s.lane_change <> 0) as lane_changes
    from step_features() as s
    inner join config as c on s.run = c.run
    where
        s.phase in ('eval', against)
        and s.cls = 'AV'
        and s.t >= coalesce(from_s, c.loading_s)
    group by s.run, s.phase, s.scenario, s.episode, s.veh
),

paired as (
    select
        d.run,
        d.scenario,
        d.episode,
        d.veh,
        d.lane_changes > 0 as moved,
        d.lane_changes,
        d.speed_mps - c.speed_mps as speed_diff_mps,
        d.reward - c.reward as reward_diff
    from per_vehicle as d
    left join twins as w
        on
            w.run = d.run
            and w.phase = d.phase
            and w.scenario = d.scenario
            and w.episode = d.episode
            and w.twin_run = d.run
            and w.twin_phase = against
    left join per_vehicle as c
        on
            c.run = d.run
            and c.phase = against
            and c.scenario = d.scenario
            and c.episode = w.twin_episode
            and c.veh = d.veh
    where d.phase = 'eval'
),

paired_episodes as (
    select
        run,
        scenario,
        count(distinct episode) as n_episodes
    from paired
    group by run, scenario
),

final as (
    select
        p.run,
        p.scenario,
        against as comparator,
        p.moved,
        count(*) as vehicle_episodes,
        count(*) / any_value(e.n_episodes) as avs_per_episode,
        avg(p.lane_changes) as lane_changes_per_av,
        -- the pairs come in the join's order, which follows DuckDB's threads: ordered lists give
        -- the same digits at every run
        list_avg(list(p.speed_diff_mps order by p.episode, p.veh)) as speed_diff_mps,
        list_sum(list(p.reward_diff order by p.episode, p.veh)) / any_value(e.n_episodes)
            as reward_diff_per_episode
    from paired as p
    inner join paired_episodes as e on p.run = e.run and p.scenario = e.scenario
    group by p.run, p.scenario, p.moved
)

select * from final
