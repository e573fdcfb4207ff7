-- dispersion: per time step, how uniform the ring's traffic is: the standard deviation of
-- speeds and of spacings after standardising each to mean 1 over all vehicles at that step
-- (i.e. std / mean, the coefficient of variation; population std, since the step's vehicles
-- are the whole ring). The spacing is front bumper to front bumper (the gap plus the leader's
-- length); vehicles alone in their lane have none. Read by `equilibrium`; the figures come from
-- `step_counts`.
create or replace macro dispersion() as table
with final as (
    -- the counts' columns less the class counts and speed sums
    select * exclude (n_av, n_hv, av_speed_sum_mps, hv_speed_sum_mps)
    from step_counts
)

select * from final
