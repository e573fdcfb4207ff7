-- parameter_defaults: the default of every metric parameter, written here and nowhere else (the
-- paper's values where it states one). Each macro's parameter defaults to its field
-- (`h_s := parameter_defaults().h_s`), and each table of `materialised/` records the values it
-- was computed with (`computed_with`), which its relation compares with the caller's, so that
-- changing a value here moves every dependent number and no row cached under another value is
-- read. A parameter that defaults to a profile value (`from_s`: the run's `sim.loading_s`) is
-- `null` in its macro and read from `config`. `fetch(con, "parameter_defaults")`: one row.
--
-- - h_s, d0_m, net_of_min_gap: the platoons' constant time headway h*_AA [s], its standstill
--   slack [m], and whether the gap is measured net of SUMO's minGap (`platoon_links`);
-- - cells: the longitudinal cells of the ring the 2-D Hellinger distance counts (`hellinger`);
-- - a1, a2: the weights of platooning and segregation in M = a1 * B + a2 * H (`spatial_org`);
-- - dx_m, dt_s: the Edie cells' section length [m] and interval [s] (`edie_cells`);
-- - speed_tol, spacing_tol, hold_s, window_s: the equilibrium criteria, how long they must hold
--   [s] and the window sampled after it [s] (`equilibrium`);
-- - taus, twin_window: the Pareto tolerances and which window of the baseline twin is sampled
--   (`pareto`);
-- - window_share, tol: the training curve's window (share of its episodes) and its flatness
--   tolerance (`convergence`);
-- - against: the comparator `policy_gain_split` pairs the DQN with;
-- - window_kind: the Edie cells the game benchmark reads (`benchmark_cells`);
-- - tol_m: the distance a steps row may be off its speed (`test_moves_match_speeds`).
create or replace macro parameter_defaults() as {
    'h_s': 1.0,
    'd0_m': 1.0,
    'net_of_min_gap': true,
    'cells': 10,
    'a1': 0.5,
    'a2': 1.0,
    'dx_m': 250,
    'dt_s': 8,
    'speed_tol': 0.2,
    'spacing_tol': 0.35,
    'hold_s': 20,
    'window_s': 600,
    'taus': [0, 0.01, 0.02, 0.03, 0.04, 0.05],
    'twin_window': 'eval',
    'window_share': 0.1,
    'tol': 0.02,
    'against': 'keep',
    'window_kind': 'loaded',
    'tol_m': 0.01
}
