"""Profiles: the shipped ones load; malformed ones stop with one line, exit 2, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import run_cli

from collect.profile import load_profile

_FLEETS = 'name = "x"\nscenarios = ["d40_av50"]\n[[fleets]]\nname = "a"\nshare = 0.5\n'
BAD = {
    "unknown key": (
        'name = "x"\nscenarios = ["d40_av50"]\n[sim]\nstep_len = 1.0\n',
        "sim.step_len",
    ),
    "wrong type": ('name = "x"\nscenarios = ["d40_av50"]\n[sim]\nsim_s = "long"\n', "sim.sim_s"),
    "out of range": ('name = "x"\nscenarios = ["d40_av50"]\n[sim]\nstep_s = -1.0\n', "sim.step_s"),
    "bad scenario": ('name = "x"\nscenarios = ["d40av50"]\n', "d40av50"),
    "reversed speeds": (
        'name = "x"\nscenarios = ["d40_av50"]\n[vehicles]\nhv_max_speed_mps = [25.0, 17.5]\n',
        "vehicles.hv_max_speed_mps",
    ),
    "not toml": ('name = "x\nscenarios = [\n', "not valid TOML"),
    "missing name": ('scenarios = ["d40_av50"]\n', "name"),
    "unknown phase": ('name = "x"\nscenarios = ["d40_av50"]\nphases = ["warmup"]\n', "phases"),
    "loading after end": (
        'name = "x"\nscenarios = ["d40_av50"]\n[sim]\nsim_s = 50.0\n',
        "sim.loading_s",
    ),
    "too dense": ('name = "x"\nscenarios = ["d300_av50"]\n', "insertion slots"),
    # every float finite: NaN passes no range check, so it is refused before any
    "nan sim_s": ('name = "x"\nscenarios = ["d40_av50"]\n[sim]\nsim_s = nan\n', "sim.sim_s"),
    "nan accel": (
        'name = "x"\nscenarios = ["d40_av50"]\n[vehicles]\naccel_mps2 = nan\n',
        "vehicles.accel_mps2 = nan: must be a finite number",
    ),
    "nan gamma": ('name = "x"\nscenarios = ["d40_av50"]\n[dqn]\ngamma = nan\n', "dqn.gamma"),
    "inf step": ('name = "x"\nscenarios = ["d40_av50"]\n[sim]\nstep_s = inf\n', "finite"),
    "-inf decay": (
        'name = "x"\nscenarios = ["d40_av50"]\n[dqn]\nepsilon_decay_episodes = -inf\n',
        "dqn.epsilon_decay_episodes",
    ),
    "nan in a pair": (
        'name = "x"\nscenarios = ["d40_av50"]\n[vehicles]\nav_max_speed_mps = [nan, 30.0]\n',
        "vehicles.av_max_speed_mps",
    ),
    # names: ASCII [a-z0-9_], matched whole
    "scenario with newline": ('name = "x"\nscenarios = ["d25_av50\\n"]\n', "scenario"),
    "arabic-indic density": ('name = "x"\nscenarios = ["d\u0662\u0665_av50"]\n', "scenario"),
    "name leaving its folder": ('name = "../x"\nscenarios = ["d40_av50"]\n', "name '../x'"),
    "upper-case name": ('name = "X"\nscenarios = ["d40_av50"]\n', "name 'X'"),
    "empty name": ('name = ""\nscenarios = ["d40_av50"]\n', "name ''"),
    "no scenarios": ('name = "x"\nscenarios = []\n', "scenarios"),
    # the decision problem's keys: [control], each validated; under [dqn] they name their place
    "moved to control": (
        'name = "x"\nscenarios = ["d40_av50"]\n[dqn]\nw_lane_change = 3.0\n',
        "dqn.w_lane_change: moved to [control] (the decision problem's section); write it as "
        "control.w_lane_change",
    ),
    "negative politeness": (
        'name = "x"\nscenarios = ["d40_av50"]\n[control]\nw_follower = -0.5\n',
        "control.w_follower = -0.5: must be in [0.0, 100.0]",
    ),
    "mode out of range": (
        'name = "x"\nscenarios = ["d40_av50"]\n[control]\nlane_change_mode = 5000\n',
        "control.lane_change_mode = 5000: must be in [0, 4095]",
    ),
    "zero request": (
        'name = "x"\nscenarios = ["d40_av50"]\n[control]\nrequest_s = 0.0\n',
        "control.request_s = 0.0: must be in (0.0, 60.0]",
    ),
    "assertive zero": (
        'name = "x"\nscenarios = ["d40_av50"]\n[control]\nav_lc_assertive = 0.0\n',
        "control.av_lc_assertive",
    ),
    "cooperative above 1": (
        'name = "x"\nscenarios = ["d40_av50"]\n[control]\nav_lc_cooperative = 1.5\n',
        "control.av_lc_cooperative = 1.5: must be in [0.0, 1.0]",
    ),
    "negative lookahead": (
        'name = "x"\nscenarios = ["d40_av50"]\n[control]\nav_lc_strategic_lookahead_m = -1.0\n',
        "control.av_lc_strategic_lookahead_m",
    ),
    "mask not a bool": (
        'name = "x"\nscenarios = ["d40_av50"]\n[control]\nmask_unsafe_changes = 1\n',
        "control.mask_unsafe_changes = 1: must be true or false",
    ),
    "seek fleet unknown policy": (
        _FLEETS + '[[fleets]]\nname = "b"\nshare = 0.5\npolicy = "ppo"\n',
        "fleets[1].policy = 'ppo': must be one of dqn, keep, random, seek",
    ),
    # fleets: an array of tables, validated like every other key
    "fleets not tables": ('name = "x"\nscenarios = ["d40_av50"]\nfleets = 2\n', "[[fleets]]"),
    "fleet unknown key": (
        _FLEETS + '[[fleets]]\nname = "b"\nshare = 0.5\ncolour = "red"\n',
        "fleets[1].colour: unknown key; allowed: name, policy, share, shares_network_with",
    ),
    "fleet without share": (_FLEETS + '[[fleets]]\nname = "b"\n', "fleets[1].share: missing"),
    "fleet share out of range": (
        _FLEETS + '[[fleets]]\nname = "b"\nshare = 0.0\n',
        "fleets[1].share = 0.0: must be in (0.0, 1.0]",
    ),
    "fleet shares not adding up": (
        _FLEETS + '[[fleets]]\nname = "b"\nshare = 0.4\n',
        "fleets: shares 0.5 + 0.4 = 0.9: must add up to 1",
    ),
    "fleet policy unknown": (
        _FLEETS + '[[fleets]]\nname = "b"\nshare = 0.5\npolicy = "ppo"\n',
        "fleets[1].policy = 'ppo': must be one of dqn, keep, random",
    ),
    "fleet name repeated": (
        _FLEETS + '[[fleets]]\nname = "a"\nshare = 0.5\n',
        "fleets[1].name = 'a': must not repeat",
    ),
    "fleet name not a folder": (
        _FLEETS + '[[fleets]]\nname = "B/1"\nshare = 0.5\n',
        "fleets[1].name 'B/1'",
    ),
    "no dqn fleet": (
        'name = "x"\nscenarios = ["d40_av50"]\n[[fleets]]\nname = "a"\nshare = 1.0\n'
        'policy = "keep"\n',
        'no fleet has policy = "dqn"',
    ),
    "sharing an unknown network": (
        _FLEETS + '[[fleets]]\nname = "b"\nshare = 0.5\nshares_network_with = "c"\n',
        "fleets[1].shares_network_with = 'c': must name another dqn fleet with a network of its "
        "own (a)",
    ),
    "sharing a keep fleet's network": (
        'name = "x"\nscenarios = ["d40_av50"]\n[[fleets]]\nname = "a"\nshare = 0.5\n'
        'policy = "keep"\n[[fleets]]\nname = "b"\nshare = 0.5\nshares_network_with = "a"\n',
        "fleets[1].shares_network_with = 'a': must name another dqn fleet",
    ),
    "a keep fleet sharing a network": (
        _FLEETS + '[[fleets]]\nname = "b"\nshare = 0.5\npolicy = "keep"\n'
        'shares_network_with = "a"\n',
        'only a fleet of policy = "dqn" has a network to share',
    ),
    "retired key": (
        'name = "x"\nscenarios = ["d40_av50"]\n[train]\ncheckpoint_every = 2\n',
        "train.checkpoint_every: unknown key",
    ),
}


@pytest.mark.parametrize("name", ["smoke", "demo", "paper"])
def test_shipped_profiles_load(name: str) -> None:
    profile = load_profile(name)
    assert profile.name == name
    assert profile.sim.loading_s == 100.0 and profile.vehicles.tau_hv_s == 1.5
    if name == "smoke":
        assert "d70_av75" in profile.scenarios and len(profile.scenarios) == 2
        assert 200.0 <= profile.sim.sim_s <= 300.0
    if name == "paper":
        assert len(profile.scenarios) == 12 and profile.sim.sim_s == 1200.0
        # the paper's whole protocol: training, evaluation, its twins and the comparators
        assert profile.phases == ("baseline", "train", "eval", "keep", "random", "seek")
        assert (profile.train.episodes, profile.train.warmup_episodes) == (2000, 30)
        assert profile.train.sim_s == 1200.0 and profile.eval.episodes == 10


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_profile_gives_one_line_and_exit_2(case: str, tmp_path: Path) -> None:
    text, needle = BAD[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    lake = tmp_path / "lake"
    result = run_cli("collect", "run", "--profile", str(path), "--lake", str(lake), check=False)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert needle in lines[0]
    assert not lake.exists()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--profile", "nosuch"], "no such profile"),
        (["--profile", "smoke", "--workers", "0"], "--workers"),
        (["--profile", "smoke", "--scenarios", "d40_av50,x"], "'x'"),
        (["--profile", "smoke", "--phases", "play"], "--phases"),
        # empty values never mean the defaults
        (["--profile", "smoke", "--phases", ""], "--phases ''"),
        (["--profile", "smoke", "--phases", "train,"], "--phases 'train,'"),
        (["--profile", "smoke", "--scenarios", ""], "--scenarios ''"),
        (["--profile", "smoke", "--run", ""], "--run ''"),
        # run names become folder names: none can leave its folder
        (["--profile", "smoke", "--run", ".."], "--run '..'"),
        (["--profile", "smoke", "--run", "a/b"], "--run 'a/b'"),
        (["--profile", "smoke", "--run", "run=x"], "--run 'run=x'"),
        (["--profile", "smoke", "--scenarios", "d\u0664\u0660_av50"], "scenario"),
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(args: list[str], needle: str, tmp_path) -> None:
    lake = tmp_path / "lake"
    result = run_cli("collect", "run", *args, "--lake", str(lake), check=False)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], result.stderr
    assert not lake.exists()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--run", "..", "--phase", "eval", "--scenario", "d40_av50"], "--run '..'"),
        (["--run", "smoke", "--phase", "eval", "--scenario", "d40_av50\n"], "scenario"),
        (["--run", "smoke", "--phase", "warmup", "--scenario", "d40_av50"], "--phase"),
        (["--run", "smoke", "--phase", "eval", "--scenario", "d40_av50"], "not committed"),
    ],
)
def test_bad_verify_arguments_give_one_line_and_exit_2(
    args: list[str], needle: str, tmp_path
) -> None:
    lake = tmp_path / "lake"
    result = run_cli("collect", "verify", "--lake", str(lake), *args, "--episode", "0", check=False)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], result.stderr
    assert not lake.exists()


def test_every_profile_of_the_project_loads(tmp_path: Path) -> None:
    """The shipped profiles, the experiments' and the one `bench.ray` writes: a profile rule
    tightened later must not break `make bench` or an experiment unseen."""
    from bench.ray import LONG_PROFILE, PROFILE

    root = Path(__file__).resolve().parent.parent
    paths = sorted((root / "collect" / "profiles").glob("*.toml"))
    # every experiment profile kept in the tree runs with today's collect (the scripts and
    # profiles of docs/dqn-investigation.md sections 1-6 live in git history, at 330b18e)
    paths += sorted((root / "docs" / "experiments").glob("*.toml"))
    for name, text in (("sweep_bench", PROFILE), ("sweep_bench_long", LONG_PROFILE)):
        (tmp_path / f"{name}.toml").write_text(text)
        paths.append(tmp_path / f"{name}.toml")
    assert len(paths) >= len(list((root / "collect" / "profiles").glob("*.toml"))) + 7
    for path in paths:
        assert load_profile(path).name, path
