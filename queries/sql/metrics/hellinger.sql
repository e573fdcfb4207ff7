-- hellinger: per time step, the Hellinger distance between the AV and HV
-- distributions over lanes (h1) and over lanes x `cells` equal longitudinal cells of the ring (h2;
-- the paper's 3 x 10), from `step_stats`. 0 = identically distributed (fully mixed), 1 = disjoint
-- (fully separate).
--
-- With p, q the AV and HV shares of the cells, H^2 = 1/2 sum (sqrt p - sqrt q)^2 = 1 - sum sqrt(pq),
-- so each distance is sqrt(1 - sum sqrt(n_av * n_hv) / sqrt(N_av * N_hv)) over per-cell counts.
-- A vehicle's cell is that of its front bumper (`step_features`); null when a class is absent.
create or replace macro hellinger(cells := parameter_defaults().cells) as table
with final as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        n_av,
        n_hv,
        h1,
        h2
    from step_stats(cells := cells)
)

select * from final
