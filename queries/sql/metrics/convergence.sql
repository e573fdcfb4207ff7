-- convergence: per run and scenario, when the training reward curve flattened. The curve is
-- each training episode's total AV reward (`episodes.total_reward`) from the end of the random
-- warm-up (`train.warmup_episodes`, from `config`) on. With w = window_share of those episodes
-- (at least 1), the curve is flat at episode count e when the mean of episodes [e - w, e) lies
-- within tol (relative) of the mean of [e - 2w, e - w). `flat_at_end`: flat at the last
-- episode (the issue's "last 10 % within 2 % of the preceding 10 %"); `converged_at`: the
-- first e from which the curve stays flat to the end (counted in episodes from the first one,
-- warm-up included), null unless flat at the end. A flat curve shows that training stopped
-- changing its reward, not that it learned well: judge that against `keep` (`policy_check`).
create or replace macro convergence(
    window_share := parameter_defaults().window_share,
    tol := parameter_defaults().tol
) as table
with curve as (
    select
        e.run,
        e.scenario,
        e.episode,
        e.total_reward
    from episode_records as e
    inner join config as c on e.run = c.run
    where e.phase = 'train' and e.episode >= c.warmup_episodes
),

sized as (
    select
        run,
        scenario,
        count(*) as n,
        min(episode) as first_episode,
        max(episode) + 1 as episodes,
        greatest(1, round(window_share * count(*)))::integer as w
    from curve
    group by run, scenario
),

cumulative as (
    -- cs: the reward summed over the curve's episodes before `upto`
    select
        c.run,
        c.scenario,
        c.episode + 1 as upto,
        sum(c.total_reward) over (
            partition by c.run, c.scenario order by c.episode
        ) as cs
    from curve as c
    union all
    select
        run,
        scenario,
        first_episode as upto,
        0.0 as cs
    from sized
),

ends as (
    select
        a.run,
        a.scenario,
        a.upto as e,
        (a.cs - b.cs) / s.w as last_mean,
        (b.cs - p.cs) / s.w as previous_mean
    from cumulative as a
    inner join sized as s on a.run = s.run and a.scenario = s.scenario
    inner join cumulative as b
        on a.run = b.run and a.scenario = b.scenario and b.upto = a.upto - s.w
    inner join cumulative as p
        on a.run = p.run and a.scenario = p.scenario and p.upto = a.upto - 2 * s.w
),

flags as (
    select
        *,
        abs(last_mean / previous_mean - 1) <= tol as flat
    from ends
),

final as (
    select
        s.run,
        s.scenario,
        s.episodes,
        s.w as window_episodes,
        any_value(f.last_mean) filter (where f.e = s.episodes) as last_mean,
        any_value(f.previous_mean) filter (where f.e = s.episodes) as previous_mean,
        any_value(f.last_mean / f.previous_mean) filter (where f.e = s.episodes) as end_ratio,
        coalesce(bool_or(f.flat) filter (where f.e = s.episodes), false) as flat_at_end,
        case
            when coalesce(bool_or(f.flat) filter (where f.e = s.episodes), false)
                then coalesce(
                    max(f.e) filter (where not f.flat) + 1,
                    min(f.e)
                )
        end as converged_at
    from sized as s
    left join flags as f on s.run = f.run and s.scenario = f.scenario
    group by s.run, s.scenario, s.episodes, s.w
)

-- one row per run and scenario, in that order (the group by alone leaves the order to the plan)
select * from final
order by run, scenario
