-- step_stats_from_steps: per time step, in ONE pass over steps (`step_features`), every per-step
-- value the per-step metrics read (`step_counts`, `platoon_links`, `hellinger`,
-- `lane_change_freq`, `policy_check`), so that the default-parameter suite reads steps once (and
-- `edie_cells_from_steps` once more) instead of once per metric. The rows are grouped by step
-- and lane with plain aggregates (no per-row lists), then the lanes by step:
--
-- - the vehicles, the AV and HV counts, the class speed sums and the AVs' reward sum; the mean
--   speed and spacing and their standardised spreads (std / mean, population std; the spacing is
--   front bumper to front bumper, vehicles alone in their lane have none), from sums and sums of
--   squares (var = (sum x^2 - (sum x)^2 / N) / N: speeds and spacings are tens of metres, so
--   the cancellation costs about 1e-12 of the variance; Welford's update per row costs a division);
-- - `h1`, `h2`: the AV/HV Hellinger distances over lanes and over lanes x `cells` (what they mean:
--   `hellinger`). Up to 16 cells, each lane's per-cell class counts are packed
--   bits = 64 / cells bits a cell into one 128-bit sum, AVs in the low half, HVs in the high (an AV
--   in cell k adds 2^(bits k), an HV 2^(64 + bits k)): one plain sum for both classes, which a
--   lane unpacks once. A count that would not fit (64 / cells bits: 63 vehicles of a class in one
--   cell at the paper's 10 cells) stops the query with an error. More than 16 cells are counted
--   per cell from the same rows (`cell_counts`, from `features`: binding step_features a second
--   time cost every caller of step_stats() about 13 ms of planning);
-- - `n_links`, `n_av_in_platoons`, `n_platoons`: the paper's platoons (`platoon_links`
--   says what they are). Each lane's leader relation is one cycle, so the links form paths and at
--   most one closed ring per lane, and each path has one head (a leader of a link, not linked
--   itself): with a lane's linked AVs and the leaders of its links as bit strings over the
--   vehicle numbers (0 to 1023: an episode of more vehicles stops with an error), its heads are the leaders less the linked, its members the links
--   plus the heads, and its platoons the heads, or one closed ring where links leave no head;
-- - `lane_changers`: the vehicles whose lane change completed this step, in ascending order.
create or replace macro step_stats_from_steps(
    h_s := parameter_defaults().h_s,
    d0_m := parameter_defaults().d0_m,
    net_of_min_gap := parameter_defaults().net_of_min_gap,
    cells := parameter_defaults().cells
) as table
with features as (
    select *
    from step_features(h_s := h_s, d0_m := d0_m, net_of_min_gap := net_of_min_gap, cells := cells)
),

lane_sums as (
    -- products with 0/1 class flags rather than filtered aggregates, which cost a selection each
    select
        run,
        phase,
        scenario,
        episode,
        t,
        lane,
        count(*) as n_vehicles,
        sum(is_av) as n_av,
        sum(speed_mps * is_av) as av_speed_sum_mps,
        sum(speed_mps * (1 - is_av)) as hv_speed_sum_mps,
        sum(reward * is_av) as av_reward,
        sum(speed_mps) as speed_sum_mps,
        sum(speed_mps * speed_mps) as speed_sq_sum,
        count(spacing_m) as n_spacings,
        sum(spacing_m) as spacing_sum_m,
        sum(spacing_m * spacing_m) as spacing_sq_sum,
        sum(cast(1 as hugeint) << ((64 // cells) * (cell % 16) + 64 * (1 - is_av))) as packed_cells,
        sum(cast(linked as integer)) as n_links,
        bitstring_agg(veh, 0, 1023) filter (where linked) as followers,
        bitstring_agg(leader, 0, 1023) filter (where linked) as leaders,
        coalesce(list(veh) filter (where lane_change != 0), []) as lane_changers
    from (
        select
            *,
            cast(cls = 'AV' as integer) as is_av
        from features
    )
    group by run, phase, scenario, episode, t, lane
),

lanes as (
    select
        *,
        n_vehicles - n_av as n_hv,
        coalesce(bit_count(leaders & ~followers), 0) as n_heads,
        -- the packed counts: `bits` a cell, AVs in the low 64 bits, HVs in the high 64
        64 // cells as bits,
        cast((cast(1 as hugeint) << (64 // cells)) - 1 as ubigint) as mask,
        cast(packed_cells & cast(18446744073709551615 as hugeint) as ubigint) as av_word,
        cast(packed_cells >> 64 as ubigint) as hv_word
    from lane_sums
),

lane_overlaps as (
    select
        *,
        -- a cell holding 2^bits vehicles of a class would carry into the next: only a lane with
        -- that many of a class can, and there the unpacked counts must add up
        case
            when cells > 16 then null
            when
                (n_av <= mask and n_hv <= mask)
                or (
                    list_sum(list_transform(range(cells), lambda k: (av_word >> (bits * k)) & mask))
                    = n_av
                    and list_sum(list_transform(range(cells), lambda k: (hv_word >> (bits * k)) & mask))
                    = n_hv
                )
                then list_sum(
                    list_transform(
                        range(cells),
                        lambda k: sqrt(
                            cast((av_word >> (bits * k)) & mask as double)
                            * cast((hv_word >> (bits * k)) & mask as double)
                        )
                    )
                )
            else error('step_stats: 2^(64 / cells) or more vehicles of a class in one cell')
        end as cell_overlap
    from lanes
),

cell_counts as (
    -- more than 16 cells: the plain per-cell counts
    select
        run,
        phase,
        scenario,
        episode,
        t,
        count(*) filter (where cls = 'AV') as n_av,
        count(*) filter (where cls = 'HV') as n_hv
    from features
    where cells > 16
    group by run, phase, scenario, episode, t, lane, cell
),

cell_overlaps as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        sum(sqrt(n_av * n_hv)) as cell_overlap
    from cell_counts
    group by all
),

step_sums as (
    select
        run,
        phase,
        scenario,
        episode,
        t,
        cast(sum(n_vehicles) as bigint) as n_vehicles,
        cast(sum(n_av) as bigint) as n_av,
        cast(sum(n_hv) as bigint) as n_hv,
        sum(av_speed_sum_mps) as av_speed_sum_mps,
        sum(hv_speed_sum_mps) as hv_speed_sum_mps,
        sum(av_reward) as av_reward,
        sum(speed_sum_mps) / sum(n_vehicles) as speed_mean_mps,
        sum(speed_sq_sum) - sum(speed_sum_mps) ^ 2 / sum(n_vehicles) as speed_m2,
        cast(sum(n_spacings) as bigint) as n_spacings,
        sum(spacing_sum_m) / nullif(sum(n_spacings), 0) as spacing_mean_m,
        sum(spacing_sq_sum) - sum(spacing_sum_m) ^ 2 / nullif(sum(n_spacings), 0) as spacing_m2,
        sum(sqrt(n_av * n_hv)) as lane_overlap,
        sum(cell_overlap) as cell_overlap,
        cast(sum(n_links) as bigint) as n_links,
        cast(sum(n_links + n_heads) as bigint) as n_av_in_platoons,
        -- a lane whose links leave no head is one closed ring
        cast(sum(case when n_links > 0 and n_heads = 0 then 1 else n_heads end) as bigint)
            as n_platoons,
        -- sorted: the lanes come in the order the threads deliver them
        list_sort(flatten(list(lane_changers))) as lane_changers
    from lane_overlaps
    group by all
),

final as (
    select
        s.run,
        s.phase,
        s.scenario,
        s.episode,
        s.t,
        s.n_vehicles,
        s.speed_mean_mps,
        sqrt(greatest(s.speed_m2, 0) / s.n_vehicles) / nullif(s.speed_mean_mps, 0) as speed_sd,
        s.spacing_mean_m,
        sqrt(greatest(s.spacing_m2, 0) / s.n_spacings) / nullif(s.spacing_mean_m, 0) as spacing_sd,
        s.n_av,
        s.n_hv,
        s.av_speed_sum_mps,
        s.hv_speed_sum_mps,
        s.av_reward,
        -- greatest() would skip a null, so the undefined case is spelled out; the clamp only
        -- absorbs rounding (overlap <= 1)
        case
            when s.n_av > 0 and s.n_hv > 0
                then sqrt(greatest(0, 1 - s.lane_overlap / sqrt(s.n_av * s.n_hv)))
        end as h1,
        case
            when s.n_av > 0 and s.n_hv > 0
                then sqrt(
                    greatest(0, 1 - coalesce(s.cell_overlap, c.cell_overlap) / sqrt(s.n_av * s.n_hv))
                )
        end as h2,
        s.n_links,
        s.n_av_in_platoons,
        s.n_platoons,
        s.lane_changers
    from step_sums as s
    left join cell_overlaps as c using (run, phase, scenario, episode, t)
)

select * from final
