-- episode_stats: per episode of every phase but train, the AVs' reward summed over the AVs and
-- the steps at t >= from_s (default: each run's `sim.loading_s`, `config`), and each class's
-- speed sum [m/s] and vehicle-steps over the same steps, from the per-step sums `step_stats`
-- caches at its defaults (`step_stats_defaults`, which holds no train episode; reading the table
-- itself spares the plan a train branch). One definition of an episode's reward and speeds, read
-- by `policy_check` and `run_compare`.
create or replace macro episode_stats(from_s := null) as table
with final as (
    select
        s.run,
        s.phase,
        s.scenario,
        s.episode,
        sum(s.av_reward) as av_reward,
        sum(s.av_speed_sum_mps) as av_speed_sum_mps,
        sum(s.n_av) as av_steps,
        sum(s.hv_speed_sum_mps) as hv_speed_sum_mps,
        sum(s.n_hv) as hv_steps
    from step_stats_defaults as s
    inner join config as c on s.run = c.run
    where s.t >= coalesce(from_s, c.loading_s)
    group by s.run, s.phase, s.scenario, s.episode
)

select * from final
