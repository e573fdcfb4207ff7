-- run_compare: any two policies' evaluation episodes compared on the seeds they share, per
-- scenario and class (AV, HV). A policy is an arm: a run's `eval` phase (the built-in DQN, or
-- the policy an environment run names, `runs.profile ->> 'policy'`), its comparators `keep`,
-- `random`, `seek`, or its `baseline` (no control). Every ordered pair of arms of `runs` (a list
-- of run names; null: every run) with at least one twin pair gives a row per scenario and class:
--
-- - n_pairs: twin pairs (`twins`); speed_a_mps, speed_b_mps: the mean over them of each episode's
--   mean speed of the class [m/s] at t >= from_s (default: each run's `sim.loading_s`, `config`);
--   speed_diff_mps: the mean paired difference a - b, speed_diff_se_mps its standard error
--   (sample standard deviation of the differences / sqrt(n_pairs)), speed_t = diff / se, the
--   paired t statistic with df = n_pairs - 1 degrees of freedom (`ringlake compare` adds the
--   two-sided p value);
-- - reward_a, reward_b, reward_diff, reward_diff_se, reward_t: the same for the AVs' reward per
--   episode (summed over the AVs and the steps at t >= from_s: `episode_stats`); null
--   for HVs and for the baseline; same_reward: both runs weigh the reward alike
--   (`control.w_speed`, `control.w_lane_change`), else their rewards do not compare;
-- - lane_changes_a, lane_changes_b, lane_changes_diff, lane_changes_diff_se: lane changes per
--   vehicle of the class per episode (`lane_change_freq`), mean over the pairs, paired;
-- - the equilibrium verdict, `pareto`'s with arm b in the baseline's place: eq_pairs, the pairs
--   whose a episode reaches the paper's equilibrium (`equilibrium` at its defaults);
--   eq_speed_a_mps, eq_speed_b_mps, the class's mean speed pooled over the vehicle-timesteps of
--   a's equilibrium windows [eq_t_s, eq_t_s + 600 s) (cut at the episode's end), in a's
--   episodes and over the same windows in their twins; eq_ratio = a / b; eq_no_worse: the class
--   is at least (1 - tau) times as fast under a as under b (with b = the run's baseline, this is
--   `pareto`'s av_ok / hv_ok at tau);
-- - same_ring: both runs' `ring`, `vehicles` and `sim` sections are equal, so a seed draws the
--   same ring in both (pairs of runs that differ there share seeds but not rings).
create or replace macro run_compare(runs := null, from_s := null, tau := 0.0) as table
with arms as (
    select
        r.run,
        p.phase,
        case
            when p.phase = 'eval' then coalesce(r.profile ->> 'policy', 'dqn')
            when p.phase = 'baseline' then 'none'
            else p.phase
        end as policy,
        r.profile -> 'control' ->> 'w_speed' as w_speed,
        r.profile -> 'control' ->> 'w_lane_change' as w_lane_change,
        md5(concat(r.profile ->> 'ring', r.profile ->> 'vehicles', r.profile ->> 'sim')) as ring_key
    from runs as r
    cross join (values ('baseline'), ('eval'), ('keep'), ('random'), ('seek')) as p (phase)
    where runs is null or list_contains(runs, r.run)
),

per_episode as (
    select
        s.run,
        s.phase,
        s.scenario,
        s.episode,
        s.av_reward,
        s.av_speed_sum_mps / nullif(s.av_steps, 0) as av_speed_mps,
        s.hv_speed_sum_mps / nullif(s.hv_steps, 0) as hv_speed_mps
    from episode_stats(from_s := from_s) as s
    semi join arms as a on s.run = a.run and s.phase = a.phase
),

lane_changes as (
    select
        run,
        phase,
        scenario,
        episode,
        cls,
        avg(lane_changes) as lane_changes
    from lane_change_freq(from_s := from_s)
    where phase in ('baseline', 'eval', 'keep', 'random', 'seek')
    group by run, phase, scenario, episode, cls
),

episode_values as (
    -- one row per arm's episode and class
    select
        e.run,
        e.phase,
        e.scenario,
        e.episode,
        e.seed,
        k.cls,
        case when k.cls = 'AV' then p.av_speed_mps else p.hv_speed_mps end as speed_mps,
        case when k.cls = 'AV' and e.phase != 'baseline' then p.av_reward end as reward,
        l.lane_changes
    from episode_records as e
    inner join per_episode as p using (run, phase, scenario, episode)
    cross join (values ('AV'), ('HV')) as k (cls)
    left join lane_changes as l using (run, phase, scenario, episode, cls)
),

arm_episodes as (
    select distinct
        run,
        phase,
        scenario,
        episode,
        seed
    from episode_values
),

pairs as (
    -- the arms' episodes and their twins among them (`twins`: same scenario and seed, whatever
    -- the runs and phases), a on the left
    select
        t.run as run_a,
        t.phase as phase_a,
        t.twin_run as run_b,
        t.twin_phase as phase_b,
        t.scenario,
        t.seed,
        t.episode as episode_a,
        t.twin_episode as episode_b
    from twins as t
    semi join arm_episodes as ea
        on
            t.run = ea.run
            and t.phase = ea.phase
            and t.scenario = ea.scenario
            and t.episode = ea.episode
    semi join arm_episodes as eb
        on
            t.twin_run = eb.run
            and t.twin_phase = eb.phase
            and t.scenario = eb.scenario
            and t.twin_episode = eb.episode
),

paired as (
    select
        t.run_a,
        t.phase_a,
        t.run_b,
        t.phase_b,
        t.scenario,
        va.cls,
        t.seed,
        va.speed_mps as speed_a,
        vb.speed_mps as speed_b,
        va.reward as reward_a,
        vb.reward as reward_b,
        va.lane_changes as lane_changes_a,
        vb.lane_changes as lane_changes_b
    from pairs as t
    inner join episode_values as va
        on
            t.run_a = va.run
            and t.phase_a = va.phase
            and t.scenario = va.scenario
            and t.episode_a = va.episode
    inner join episode_values as vb
        on
            t.run_b = vb.run
            and t.phase_b = vb.phase
            and t.scenario = vb.scenario
            and t.episode_b = vb.episode
            and va.cls = vb.cls
),

stats as (
    -- float aggregates over lists ordered by seed: the same digits at every run
    select
        run_a,
        phase_a,
        run_b,
        phase_b,
        scenario,
        cls,
        count(*) as n_pairs,
        list_avg(list(speed_a order by seed)) as speed_a_mps,
        list_avg(list(speed_b order by seed)) as speed_b_mps,
        list_avg(list(speed_a - speed_b order by seed)) as speed_diff_mps,
        list_stddev_samp(list(speed_a - speed_b order by seed)) / sqrt(count(*))
            as speed_diff_se_mps,
        list_avg(list(reward_a order by seed)) as reward_a,
        list_avg(list(reward_b order by seed)) as reward_b,
        list_avg(list(reward_a - reward_b order by seed)) as reward_diff,
        list_stddev_samp(list(reward_a - reward_b order by seed)) / sqrt(count(*))
            as reward_diff_se,
        list_avg(list(lane_changes_a order by seed)) as lane_changes_a,
        list_avg(list(lane_changes_b order by seed)) as lane_changes_b,
        list_avg(list(lane_changes_a - lane_changes_b order by seed)) as lane_changes_diff,
        list_stddev_samp(list(lane_changes_a - lane_changes_b order by seed)) / sqrt(count(*))
            as lane_changes_diff_se
    from paired
    group by run_a, phase_a, run_b, phase_b, scenario, cls
),

windows as (
    -- a's equilibrium window, for a's episode and its twin
    select
        t.run_a,
        t.phase_a,
        t.run_b,
        t.phase_b,
        t.scenario,
        t.episode_a,
        t.episode_b,
        q.window_start_s as start_s,
        q.window_end_s as end_s
    from pairs as t
    inner join equilibrium() as q
        on
            t.run_a = q.run
            and t.phase_a = q.phase
            and t.scenario = q.scenario
            and t.episode_a = q.episode
    where q.eq_t_s is not null
),

window_sums as (
    select
        w.run_a,
        w.phase_a,
        w.run_b,
        w.phase_b,
        w.scenario,
        count(distinct w.episode_a) as eq_pairs,
        sum(s.av_speed_sum_mps) filter (where s.run = w.run_a and s.phase = w.phase_a)
        / nullif(sum(s.n_av) filter (where s.run = w.run_a and s.phase = w.phase_a), 0)
            as av_a_mps,
        sum(s.av_speed_sum_mps) filter (where s.run = w.run_b and s.phase = w.phase_b)
        / nullif(sum(s.n_av) filter (where s.run = w.run_b and s.phase = w.phase_b), 0)
            as av_b_mps,
        sum(s.hv_speed_sum_mps) filter (where s.run = w.run_a and s.phase = w.phase_a)
        / nullif(sum(s.n_hv) filter (where s.run = w.run_a and s.phase = w.phase_a), 0)
            as hv_a_mps,
        sum(s.hv_speed_sum_mps) filter (where s.run = w.run_b and s.phase = w.phase_b)
        / nullif(sum(s.n_hv) filter (where s.run = w.run_b and s.phase = w.phase_b), 0)
            as hv_b_mps
    from windows as w
    inner join step_counts as s
        on
            s.scenario = w.scenario
            and (
                (s.run = w.run_a and s.phase = w.phase_a and s.episode = w.episode_a)
                or (s.run = w.run_b and s.phase = w.phase_b and s.episode = w.episode_b)
            )
            and s.t >= w.start_s
            and s.t < w.end_s
    group by w.run_a, w.phase_a, w.run_b, w.phase_b, w.scenario
),

final as (
    select
        s.run_a,
        s.phase_a,
        aa.policy as policy_a,
        s.run_b,
        s.phase_b,
        ab.policy as policy_b,
        s.scenario,
        s.cls,
        s.n_pairs,
        s.n_pairs - 1 as df,
        s.speed_a_mps,
        s.speed_b_mps,
        s.speed_diff_mps,
        s.speed_diff_se_mps,
        s.speed_diff_mps / nullif(s.speed_diff_se_mps, 0) as speed_t,
        s.reward_a,
        s.reward_b,
        s.reward_diff,
        s.reward_diff_se,
        s.reward_diff / nullif(s.reward_diff_se, 0) as reward_t,
        aa.w_speed = ab.w_speed and aa.w_lane_change = ab.w_lane_change as same_reward,
        s.lane_changes_a,
        s.lane_changes_b,
        s.lane_changes_diff,
        s.lane_changes_diff_se,
        coalesce(w.eq_pairs, 0) as eq_pairs,
        case when s.cls = 'AV' then w.av_a_mps else w.hv_a_mps end as eq_speed_a_mps,
        case when s.cls = 'AV' then w.av_b_mps else w.hv_b_mps end as eq_speed_b_mps,
        eq_speed_a_mps / eq_speed_b_mps as eq_ratio,
        eq_speed_a_mps >= (1 - tau) * eq_speed_b_mps as eq_no_worse,
        aa.ring_key = ab.ring_key as same_ring
    from stats as s
    inner join arms as aa on s.run_a = aa.run and s.phase_a = aa.phase
    inner join arms as ab on s.run_b = ab.run and s.phase_b = ab.phase
    left join window_sums as w
        on
            s.run_a = w.run_a
            and s.phase_a = w.phase_a
            and s.run_b = w.run_b
            and s.phase_b = w.phase_b
            and s.scenario = w.scenario
)

select * from final
order by run_a, phase_a, run_b, phase_b, scenario, cls
