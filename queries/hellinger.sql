-- hellinger: per time step, the Hellinger distance between the AV and HV distributions over
-- lanes (h1) and over lanes x `cells` equal longitudinal cells of the ring (h2; the paper's
-- 3 x 10). 0 = identically distributed (fully mixed), 1 = disjoint (fully separate).
--
-- With p, q the AV and HV shares of the cells, H^2 = 1/2 sum (sqrt p - sqrt q)^2 = 1 - sum sqrt(pq),
-- so each distance is sqrt(1 - sum sqrt(n_av * n_hv) / sqrt(N_av * N_hv)) over per-cell counts.
-- A vehicle's cell is that of its front bumper; null when a class is absent.
create or replace macro hellinger(cells := 10) as table
with cell_counts as (
    select
        s.run,
        s.phase,
        s.scenario,
        s.episode,
        s.t,
        s.lane,
        -- pos_m may round up to the ring length in float32: the modulo puts it back in cell 0
        cast(floor(s.pos_m / (c.ring_m / cells)) as integer) % cells as cell,
        count(*) filter (where s.cls = 'AV') as n_av,
        count(*) filter (where s.cls = 'HV') as n_hv
    from steps as s
    inner join config as c using (run)
    group by all
),

lane_counts as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        lane,
        sum(n_av) as n_av,
        sum(n_hv) as n_hv,
        sum(sqrt(n_av * n_hv)) as cell_overlap
    from cell_counts
    group by all
),

step_counts as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        cast(sum(n_av) as bigint) as n_av,
        cast(sum(n_hv) as bigint) as n_hv,
        sum(sqrt(n_av * n_hv)) as lane_overlap,
        sum(cell_overlap) as cell_overlap
    from lane_counts
    group by all
),

final as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        n_av,
        n_hv,
        -- greatest() would skip a null, so the undefined case is spelled out; the clamp only
        -- absorbs rounding (overlap <= 1)
        case
            when n_av > 0 and n_hv > 0
                then sqrt(greatest(0, 1 - lane_overlap / sqrt(n_av * n_hv)))
        end as h1,
        case
            when n_av > 0 and n_hv > 0
                then sqrt(greatest(0, 1 - cell_overlap / sqrt(n_av * n_hv)))
        end as h2
    from step_counts
)

select * from final
