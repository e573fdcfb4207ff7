-- policy_check: per run and scenario, whether the trained DQN (`eval`) earns its own AVs more
-- reward than the comparators on the same seeds: `keep` (AVs never ask to change lane),
-- `random` (a uniformly random possible action each step) and `seek` (the lane seeker: each AV
-- asks for the possible adjacent lane whose nearest vehicle ahead is faster, by more than
-- `control.seek_gain_mps`), all under the DQN's lane-change mode. Per phase: the episodes, the mean AV reward per episode (the DQN's reward summed over
-- the AVs and the steps at t >= from_s, by default the run's `sim.loading_s` from `config`; the
-- baseline has no reward), and the mean AV and HV speeds over the same vehicle-steps (the
-- baseline's too). `dqn_beats_keep` / `dqn_beats_random` / `dqn_beats_seek`: the eval mean
-- above the comparator's (`keep_diff` / `random_diff` / `seek_diff`: eval minus comparator,
-- with `keep_diff_se` / `random_diff_se` / `seek_diff_se`
-- the standard error of the mean of the per-seed paired differences, each eval episode against
-- the comparator's episode on the same seed, `twins`); null where either phase is missing.
-- `same_as_keep`: every eval episode moved its vehicles as its keep twin did, so the DQN's AVs
-- behaved exactly as under keep: the same steps hash, or (its requests recorded in `action`
-- but never carried out) the same lane changes and the same total reward to the last bit;
-- `random_same_as_keep` the same for random: no requested lane change was ever carried out.
create or replace macro policy_check(from_s := null) as table
with per_episode as (
    select * from episode_stats(from_s := from_s)
),

per_phase as (
    select
        run,
        phase,
        scenario,
        count(*) as n_episodes,
        -- float sums over rows whose order follows DuckDB's threads, as ordered lists: the
        -- same digits at every run
        list_avg(list(av_reward order by episode)) as av_reward,
        list_sum(list(av_speed_sum_mps order by episode)) / nullif(sum(av_steps), 0) as av_speed_mps,
        list_sum(list(hv_speed_sum_mps order by episode)) / nullif(sum(hv_steps), 0) as hv_speed_mps
    from per_episode
    group by run, phase, scenario
),

paired as (
    -- the eval episode against each comparator's episode on the same seed (`twins`)
    select
        d.run,
        d.scenario,
        c.phase as comparator,
        list_stddev_samp(list(d.av_reward - c.av_reward order by d.episode)) / sqrt(count(*))
            as diff_se
    from per_episode as d
    inner join twins as w
        on
            w.run = d.run
            and w.phase = d.phase
            and w.scenario = d.scenario
            and w.episode = d.episode
            and w.twin_run = d.run
            and w.twin_phase in ('keep', 'random', 'seek')
    inner join per_episode as c
        on
            c.run = d.run
            and c.phase = w.twin_phase
            and c.scenario = d.scenario
            and c.episode = w.twin_episode
    where d.phase = 'eval'
    group by d.run, d.scenario, c.phase
),

same_hashes as (
    -- whether each comparator's episodes moved as their keep twins (eval: the DQN never changed
    -- lane; random too: no requested change was ever carried out). A request SUMO refuses is
    -- recorded in `action`, so the hashes differ while the vehicles move alike: then the lane
    -- changes and the total reward, a float sum over every AV-step, are equal to the last bit
    select
        w.run,
        w.scenario,
        bool_and(
            d.steps_sha256 = k.steps_sha256
            or (d.lane_changes = k.lane_changes and d.total_reward = k.total_reward)
        ) filter (where w.phase = 'eval') as same_as_keep,
        bool_and(
            d.steps_sha256 = k.steps_sha256
            or (d.lane_changes = k.lane_changes and d.total_reward = k.total_reward)
        ) filter (where w.phase = 'random') as random_same_as_keep
    from twins as w
    inner join episode_records as d using (run, phase, scenario, episode)
    inner join episode_records as k
        on
            k.run = w.run
            and k.phase = w.twin_phase
            and k.scenario = w.scenario
            and k.episode = w.twin_episode
    where w.phase in ('eval', 'random') and w.twin_run = w.run and w.twin_phase = 'keep'
    group by w.run, w.scenario
),

wide as (
    select
        run,
        scenario,
        any_value(n_episodes) filter (where phase = 'eval') as n_eval,
        any_value(n_episodes) filter (where phase = 'keep') as n_keep,
        any_value(n_episodes) filter (where phase = 'random') as n_random,
        any_value(n_episodes) filter (where phase = 'baseline') as n_baseline,
        any_value(av_reward) filter (where phase = 'eval') as av_reward_eval,
        any_value(av_reward) filter (where phase = 'keep') as av_reward_keep,
        any_value(av_reward) filter (where phase = 'random') as av_reward_random,
        any_value(av_speed_mps) filter (where phase = 'eval') as av_speed_eval_mps,
        any_value(av_speed_mps) filter (where phase = 'keep') as av_speed_keep_mps,
        any_value(av_speed_mps) filter (where phase = 'random') as av_speed_random_mps,
        any_value(av_speed_mps) filter (where phase = 'baseline') as av_speed_baseline_mps,
        any_value(hv_speed_mps) filter (where phase = 'eval') as hv_speed_eval_mps,
        any_value(hv_speed_mps) filter (where phase = 'keep') as hv_speed_keep_mps,
        any_value(hv_speed_mps) filter (where phase = 'random') as hv_speed_random_mps,
        any_value(hv_speed_mps) filter (where phase = 'baseline') as hv_speed_baseline_mps,
        any_value(n_episodes) filter (where phase = 'seek') as n_seek,
        any_value(av_reward) filter (where phase = 'seek') as av_reward_seek,
        any_value(av_speed_mps) filter (where phase = 'seek') as av_speed_seek_mps,
        any_value(hv_speed_mps) filter (where phase = 'seek') as hv_speed_seek_mps
    from per_phase
    group by run, scenario
),

final as (
    select
        w.*,
        w.av_reward_eval - w.av_reward_keep as keep_diff,
        pk.diff_se as keep_diff_se,
        w.av_reward_eval - w.av_reward_random as random_diff,
        pr.diff_se as random_diff_se,
        w.av_reward_eval > w.av_reward_keep as dqn_beats_keep,
        w.av_reward_eval > w.av_reward_random as dqn_beats_random,
        t.same_as_keep,
        t.random_same_as_keep,
        w.av_reward_eval - w.av_reward_seek as seek_diff,
        ps.diff_se as seek_diff_se,
        w.av_reward_eval > w.av_reward_seek as dqn_beats_seek
    from wide as w
    left join paired as pk
        on w.run = pk.run and w.scenario = pk.scenario and pk.comparator = 'keep'
    left join paired as pr
        on w.run = pr.run and w.scenario = pr.scenario and pr.comparator = 'random'
    left join paired as ps
        on w.run = ps.run and w.scenario = ps.scenario and ps.comparator = 'seek'
    left join same_hashes as t on w.run = t.run and w.scenario = t.scenario
)

select * from final
