-- step_counts: per time step, the vehicles on the ring, their mean speed and spacing
-- and the standardised spreads of both (std / mean, population std; the spacing is front bumper
-- to front bumper, vehicles alone in their lane have none), and the per-class vehicle counts and
-- speed sums, from `step_stats` (read by `dispersion`, `platoons` (the AV counts) and `pareto`
-- (class mean speeds over windows) instead of scanning steps again).
create or replace view step_counts as
with final as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        n_vehicles,
        speed_mean_mps,
        speed_sd,
        spacing_mean_m,
        spacing_sd,
        n_av,
        n_hv,
        av_speed_sum_mps,
        hv_speed_sum_mps
    from step_stats()
)

select * from final
