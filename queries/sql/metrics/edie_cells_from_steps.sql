-- edie_cells_from_steps: Edie's generalised flow, density and speed over space-time cells of the ring
-- (dx_m sections x dt_s intervals; the paper's four 250 m sections x 8 s), for AVs, HVs and ALL.
--
-- Each steps row ends one step: SUMO's (default, Euler) update moved the vehicle
-- speed_mps * step_s along its lane during (t - step_s, t], ending at pos_m. That piece of
-- trajectory is cut at section boundaries (linear in time within the step), so a vehicle that
-- crosses a boundary inside a cell leaves its distance and time in the sections it was in.
-- Only whole cells (t0_s + dt_s <= sim_s) are kept; dt_s should be a multiple of step_s.
-- Every cell appears for every class, with zero ttd/tts (and null speed) when the class is absent.
create or replace macro edie_cells_from_steps(
    dx_m := parameter_defaults().dx_m,
    dt_s := parameter_defaults().dt_s
) as table
with moves as (
    select
        s.run,
        s.phase,
        s.scenario,
        s.episode,
        s.cls,
        cast(s.speed_mps as double) * c.step_s as d_m,
        cast(s.pos_m as double) - cast(s.speed_mps as double) * c.step_s as x0_m,
        cast(s.pos_m as double) as x1_m,
        c.step_s,
        round(c.ring_m / dx_m) as n_sections,
        -- the step's midpoint decides its interval, robust to float rounding of t
        floor((s.t - c.step_s / 2) / dt_s) * dt_s as t0_s
    from steps as s
    inner join config as c using (run)
),

row_sums as (
    -- ONE group per interval, class, first section (k_first, along the unwrapped ring: x0_m may
    -- be < 0 and x1_m may reach the ring length) and number of boundaries crossed, so that no
    -- row is cut into a list of pieces: a step's first piece lies in k_first, its last in
    -- k_first + crossed, and every section between is crossed whole (none at the paper's 250 m:
    -- a step moves a few metres). Each piece's length is least(x1_m, (k + 1) * dx_m) -
    -- greatest(x0_m, k * dx_m) and its time that length / d_m * step_s (step_s when d_m = 0).
    -- `crossed` is a key, so the sums that only crossing steps use (s_per_m, last_*: meaningless
    -- where nothing is crossed, and read only where something is) need no filter, which would
    -- cost a selection per row each.
    select
        run,
        phase,
        scenario,
        episode,
        cls,
        t0_s,
        k_first,
        k_last - k_first as crossed,
        any_value(n_sections) as n_sections,
        count(*) as n_rows,
        sum(step_s / d_m) as s_per_m,
        sum(least(x1_m, (k_first + 1) * dx_m) - greatest(x0_m, k_first * dx_m)) as first_ttd_m,
        sum(
            case
                when d_m > 0
                    then (least(x1_m, (k_first + 1) * dx_m) - greatest(x0_m, k_first * dx_m))
                    / d_m * step_s
                else step_s
            end
        ) as first_tts_s,
        sum(least(x1_m, (k_last + 1) * dx_m) - greatest(x0_m, k_last * dx_m)) as last_ttd_m,
        sum((least(x1_m, (k_last + 1) * dx_m) - greatest(x0_m, k_last * dx_m)) / d_m * step_s)
            as last_tts_s
    from (
        select
            *,
            cast(floor(x0_m / dx_m) as bigint) as k_first,
            greatest(cast(ceil(x1_m / dx_m) as bigint) - 1, cast(floor(x0_m / dx_m) as bigint))
                as k_last
        from moves
    )
    group by all
),

pieces as (
    -- the groups' pieces, section by section (a few rows per interval, not per steps row)
    select
        run,
        phase,
        scenario,
        episode,
        cls,
        t0_s,
        n_sections,
        unnest(
            list_concat(
                [{'k': k_first, 'ttd_m': first_ttd_m, 'tts_s': first_tts_s}],
                list_transform(
                    range(k_first + 1, k_first + crossed),
                    lambda k: {
                        'k': k,
                        'ttd_m': n_rows * ((k + 1) * dx_m - k * dx_m),
                        'tts_s': ((k + 1) * dx_m - k * dx_m) * s_per_m
                    }
                ),
                case
                    when crossed > 0
                        then [{'k': k_first + crossed, 'ttd_m': last_ttd_m, 'tts_s': last_tts_s}]
                    else []
                end
            )
        ) as piece
    from row_sums
),

cut as (
    select
        run,
        phase,
        scenario,
        episode,
        cls,
        t0_s,
        cast(((piece.k % n_sections) + n_sections) % n_sections as integer) as section,
        piece.ttd_m as ttd_m,
        piece.tts_s as tts_s
    from pieces
),

sums as (
    -- one group per cell, each class's sum beside the sum over all (rather than grouping sets,
    -- which would build a hash table per set)
    select
        run,
        phase,
        scenario,
        episode,
        section,
        t0_s,
        sum(ttd_m) filter (where cls = 'AV') as av_ttd_m,
        sum(tts_s) filter (where cls = 'AV') as av_tts_s,
        sum(ttd_m) filter (where cls = 'HV') as hv_ttd_m,
        sum(tts_s) filter (where cls = 'HV') as hv_tts_s,
        sum(ttd_m) as all_ttd_m,
        sum(tts_s) as all_tts_s
    from cut
    group by all
),

class_sums as (
    -- one row per class present in the cell
    select
        run,
        phase,
        scenario,
        episode,
        section,
        t0_s,
        unnest(['AV', 'HV', 'ALL']) as cls,
        unnest([av_ttd_m, hv_ttd_m, all_ttd_m]) as ttd_m,
        unnest([av_tts_s, hv_tts_s, all_tts_s]) as tts_s
    from sums
),

grid_sections as (
    select
        e.run,
        e.phase,
        e.scenario,
        e.episode,
        e.sim_s,
        cast(unnest(range(cast(round(c.ring_m / dx_m) as bigint))) as integer) as section
    from episode_records as e
    inner join config as c using (run)
),

grid as (
    -- every whole cell of every episode for every class, empty
    select
        g.run,
        g.phase,
        g.scenario,
        g.episode,
        g.section,
        cast(unnest(range(cast(floor(g.sim_s / dt_s) as bigint))) * dt_s as double) as t0_s,
        k.cls,
        0.0 as ttd_m,
        0.0 as tts_s,
        true as whole
    from grid_sections as g
    cross join (values ('AV'), ('HV'), ('ALL')) as k (cls)
),

cells as (
    -- the sums put onto the grid: a union rather than a left join, so that a filter on the
    -- keys reaches the scan of steps; sums of a cut last interval have no grid row
    select
        run,
        phase,
        scenario,
        episode,
        section,
        t0_s,
        cls,
        sum(ttd_m) as ttd_m,
        sum(tts_s) as tts_s
    from (
        select * from grid
        union all by name
        select
            *,
            false as whole
        from class_sums
        where ttd_m is not null
    )
    group by all
    having bool_or(whole)
),

final as (
    select
        s.run,
        s.phase,
        s.scenario,
        s.episode,
        s.section,
        s.t0_s,
        s.cls,
        s.ttd_m,
        s.tts_s,
        s.ttd_m / (dx_m * dt_s) * u.seconds_per_hour / c.lanes as flow_vph_lane,
        s.tts_s / (dx_m * dt_s) * u.metres_per_km / c.lanes as density_vpkm_lane,
        s.tts_s / (dx_m * dt_s) * u.metres_per_mile / c.lanes as density_vpm_lane,
        s.ttd_m / nullif(s.tts_s, 0) as speed_mps,
        s.ttd_m / nullif(s.tts_s, 0) / u.mps_per_mph as speed_mph
    from cells as s
    inner join config as c using (run)
    cross join units as u
)

select * from final
