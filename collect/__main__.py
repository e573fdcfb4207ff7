"""python -m collect run --profile demo|smoke|paper|idm|bench|FILE.toml [--lake] [--run]
[--scenarios] [--phases] [--workers N] [--executor pool|ray [--address auto|HOST:PORT]]
[--set SECTION.KEY=VALUE ...] [--no-tensorboard];
python -m collect verify --run R --phase P --scenario S --episode E;
python -m collect audit [--profile] [--scenarios] [--episodes] [--sim-s] [--settings] [--cuts]
[--out FILE] (also `ringlake audit`)"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from collect.executors import EXECUTORS, ExecutorError, make_executor
from collect.network import network_xml
from collect.profile import (
    PROFILE_DIR,
    SETTINGS_KEY,
    Profile,
    ProfileError,
    check_name,
    load_profile,
    parse_scenario,
)
from lake.cli import OneLineParser, interrupt_code, interruptible, usage
from lake.layout import check_lake_path
from lake.lock import RunLock, RunLocked
from lake.schema import NETWORK_FILE, PHASES, lake_root
from lake.writer import (
    check_resumable,
    committed_episodes,
    committed_rows,
    prepare_run,
    run_bytes,
    write_run,
)


def _csv(value: str | None, option: str) -> tuple[str, ...] | None:
    """The items of a comma-separated option; None if it was not given. Empty items are refused."""
    if value is None:
        return None
    items = tuple(v.strip() for v in value.split(","))
    if not all(items):
        raise ProfileError(
            f"{option} {value!r}: must be a comma-separated list without empty items"
        )
    return items


def _usage_error(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def run_snapshot(profile: Profile, settings: Sequence[str] = ()) -> dict[str, Any]:
    """What `run.json` records of a run's profile: the resolved profile (--set applied) and,
    where given, the settings themselves; a resume must match it."""
    return profile.to_dict() | ({SETTINGS_KEY: list(settings)} if settings else {})


def run_command(args: argparse.Namespace) -> int:
    try:
        profile = load_profile(args.profile, args.settings)
        scenarios = _csv(args.scenarios, "--scenarios") or profile.scenarios
        for s in scenarios:
            parse_scenario(s)
        phases = _csv(args.phases, "--phases") or profile.phases
        for p in phases:
            if p not in PHASES:
                raise ProfileError(f"--phases: {p!r} is not a phase; allowed: {', '.join(PHASES)}")
        selected = profile.with_overrides(scenarios=scenarios, phases=phases)
        if args.no_tensorboard:  # a view, not the run's identity: its snapshot stays as loaded
            selected = selected.with_overrides(
                train=dataclasses.replace(selected.train, tensorboard=False)
            )
        run = check_name(profile.name if args.run is None else args.run, "--run")
    except ProfileError as e:
        return _usage_error(str(e))
    if args.workers is not None and args.workers < 1:
        return _usage_error(f"--workers {args.workers}: must be at least 1")
    lake = lake_root(args.lake)
    if lake.exists() and not lake.is_dir():
        return _usage_error(f"--lake {lake}: a file, not a lake folder")
    try:
        check_lake_path(lake)
    except ValueError as e:
        return _usage_error(str(e))
    try:  # before anything is written: a cluster that is not there is a usage error
        executor = make_executor(args.executor, args.workers, args.address)
    except ExecutorError as e:
        return _usage_error(str(e))
    try:  # before the lock (whose file names its holder): a refusal changes no file
        check_resumable(lake, run, run_snapshot(profile, args.settings))
    except ValueError as e:
        return _usage_error(str(e))
    try:  # before anything is written: a second writer of the run stops here, in one line
        lock = RunLock(lake, run).acquire()
    except RunLocked as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except ValueError as e:
        return _usage_error(f"--run: {e}")
    except OSError as e:
        return _usage_error(f"--lake {lake}: cannot write there ({e.strerror or e})")
    try:
        return _collect(
            profile, selected, scenarios, phases, run, lake, executor, args.workers, args.settings
        )
    finally:
        lock.release()


def _collect(
    profile, selected, scenarios, phases, run: str, lake: Path, executor, workers, settings=()
) -> int:
    try:  # the run keeps the profile as loaded: --scenarios and --phases select parts of it
        network = network_xml(profile.ring).encode()
        write_run(lake, run, run_snapshot(profile, settings), files={NETWORK_FILE: network})
        cleanup = prepare_run(lake, run)
    except ValueError as e:
        return _usage_error(str(e))
    except OSError as e:
        return _usage_error(f"--lake {lake}: cannot write there ({e.strerror or e})")
    profile = selected

    from collect.sweep import default_workers, plan, run_sweep  # torch and SUMO once input is good

    jobs = plan(profile, scenarios, phases)
    workers = workers or default_workers()
    print(
        f"ringlake: profile {profile.name}, run {run}, {len(scenarios)} scenario(s), "
        f"phases {', '.join(phases)}, {workers} worker(s), lake {lake}"
    )
    if cleanup.removed_files or cleanup.withdrawn:
        print(
            f"resume: removed {cleanup.removed_files} file(s) no commit names, withdrew "
            f"{cleanup.withdrawn} file(s) of interrupted episodes"
        )
    planned = {(run, job.phase, job.scenario, e) for job in jobs for e in job.episodes}
    before = committed_episodes(lake, run) & planned
    t0 = time.perf_counter()
    try:
        summary = run_sweep(profile, lake, run, jobs, executor)
    except KeyboardInterrupt as e:
        if sys.stderr.isatty():
            print(file=sys.stderr)  # below the progress bar
        print(
            "interrupted: committed episodes are kept, unfinished ones left no trace; "
            "run the same command again to resume",
            file=sys.stderr,
        )
        return interrupt_code(e)
    # the per-job summary first: nothing after it (a full disk) can hide it
    for failure in summary.failures:
        print(f"failed: {failure}", file=sys.stderr)
    wall = time.perf_counter() - t0
    size = run_bytes(lake, run)
    # the end line counts what the lake holds, not what the jobs that finished reported: a job
    # that failed part way (a full disk) committed its first episodes
    written = committed_rows(lake, run, planned - before)
    print(
        f"done: {len(written)} episode(s) written, {len(before)} already committed, "
        f"{sum(written.values()):,} rows, {size / 1e6:.1f} MB in run {run!r}, {wall:.1f} s wall; "
        f"lake {lake.resolve()}"
    )
    print(executor.describe())
    return 1 if summary.failures else 0


def parser() -> OneLineParser:
    """The argument parser of `python -m collect` (`main` runs what it parses)."""
    parser = OneLineParser(prog="python -m collect", description="ringlake collection")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser(
        "run",
        help="run a profile's simulations into the lake",
        **usage(
            """\
Run a profile's episodes (baseline, training, evaluation, comparators) into the lake, one
job per episode (per scenario's training) on --workers processes; committed episodes are
skipped, so the same command resumes an interrupted run. `ringlake collect` is this, then
the catalog. --set changes one profile key for this run without a TOML file; it is checked
like the profile's own keys and recorded in the run's run.json with the resolved profile.""",
            "ringlake collect --profile smoke --lake /tmp/lake",
            "ringlake collect --profile repro --scenarios d40_av50 --phases baseline,eval",
            "ringlake collect --profile smoke --set sim.sim_s=300 --set control.w_lane_change=4 "
            "--run smoke_w4",
        ),
    )
    profiles = ", ".join(sorted(p.stem for p in PROFILE_DIR.glob("*.toml")))
    run.add_argument("--profile", default="demo", help=f"{profiles} or a TOML file (default demo)")
    run.add_argument("--lake", help="lake root (default: $RINGLAKE_LAKE or data/lake)")
    run.add_argument("--run", help="run name (default: the profile's name)")
    run.add_argument("--scenarios", help="comma-separated subset, e.g. d40_av50,d70_av75")
    run.add_argument("--phases", help=f"comma-separated subset of {', '.join(PHASES)}")
    run.add_argument("--workers", type=int, help="parallel processes (default: number of cores)")
    run.add_argument("--executor", choices=EXECUTORS, default="pool", help="default: pool")
    run.add_argument("--address", help="with --executor ray: auto or HOST:PORT of a Ray cluster")
    run.add_argument(
        "--no-tensorboard", action="store_true",
        help="write no TensorBoard event files of the training (default: written beside the "
        "run, <lake>/runs/run=<run>/tensorboard/, unless the profile sets train.tensorboard = "
        "false)",
    )  # fmt: skip
    run.add_argument(
        "--set", action="append", default=[], metavar="SECTION.KEY=VALUE", dest="settings",
        help="a profile key's value for this run, repeatable (a TOML value; a bare word is a "
        "string), e.g. --set dqn.gamma=0.95 --set control.state_encoding=lanes",
    )  # fmt: skip
    verify = sub.add_parser(
        "verify",
        help="re-simulate one committed episode, compare hashes",
        **usage(
            """\
Re-simulate one committed episode from what the lake holds (the run's profile, the
episode's seed, its recorded actions or checkpoints) and compare its steps hash with the
record's: exit 0 if they match, 1 if not, 2 on bad input.""",
            "python -m collect verify --lake /tmp/lake --run smoke --phase eval "
            "--scenario d25_av50 --episode 0",
        ),
    )
    verify.add_argument("--lake", help="lake root (default: $RINGLAKE_LAKE or data/lake)")
    verify.add_argument("--run", required=True)
    verify.add_argument("--phase", required=True, choices=PHASES)
    verify.add_argument("--scenario", required=True)
    verify.add_argument("--episode", required=True, type=int)
    audit = sub.add_parser(
        "audit",
        help="the physics audit: lane changes without learning",
        **usage(
            """\
The physics audit (docs/physics-audit.md): baseline lane changes by class and ring cut, and
a lane seeker's requests under each request setting, booked with SUMO's verdict and their
outcome; one markdown table on stdout (and in --out). Nothing is written into a lake.""",
            "ringlake audit --profile repro --scenarios d40_av75 --episodes 1 --sim-s 400",
        ),
    )
    audit.add_argument("--profile", default="repro", help=f"{profiles} or a TOML file")
    audit.add_argument("--scenarios", help="comma-separated (default: the profile's)")
    audit.add_argument("--episodes", type=int, default=2, help="per scenario (default 2)")
    audit.add_argument("--sim-s", type=float, help="episode length [s] (default: the profile's)")
    audit.add_argument("--settings", help="comma-separated request settings (default: all)")
    audit.add_argument("--cuts", help="comma-separated ring cuts (default: all)")
    audit.add_argument("--out", help="also write the table to this file")
    return parser


@interruptible
def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(argv)
    if args.command == "verify":
        return verify_command(args)
    if args.command == "audit":
        return audit_command(args, shlex.join(["ringlake", *argv]))
    return run_command(args)


def audit_command(args: argparse.Namespace, command: str) -> int:
    """Print the audit's table (and write it to --out); exit 2 on bad input, nothing written."""
    from collect import audit

    try:
        profile, scenarios, settings, cuts = audit.prepare(
            load_profile(args.profile),
            args.scenarios,
            args.episodes,
            args.sim_s,
            args.settings,
            args.cuts,
            args.out,
        )
    except ProfileError as e:
        return _usage_error(str(e))
    text = audit.run(profile, scenarios, args.episodes, settings, cuts, command, args.out)
    print(text, end="")
    return 0


def verify_command(args: argparse.Namespace) -> int:
    """Exit 0 if the re-simulated steps hash matches the record, 1 if not, 2 on bad input."""
    from collect.verify import VerifyError, verify_episode  # torch only when verifying

    try:
        check_name(args.run, "--run")
        parse_scenario(args.scenario)
    except ProfileError as e:
        return _usage_error(str(e))
    lake = lake_root(args.lake)
    try:
        verdict = verify_episode(lake, args.run, args.phase, args.scenario, args.episode)
    except (VerifyError, ProfileError) as e:
        return _usage_error(str(e))
    what = f"{args.run} {args.phase} {args.scenario} episode {args.episode}"
    if verdict.ok:
        print(f"{what}: re-simulated, steps hash matches ({verdict.resimulated[:16]})")
        return 0
    print(
        f"{what}: re-simulated, steps hash differs: recorded "
        f"{verdict.recorded[:16]}, re-simulated {verdict.resimulated[:16]}",
        file=sys.stderr,
    )
    return 1


if __name__ == "__main__":
    sys.exit(main())
