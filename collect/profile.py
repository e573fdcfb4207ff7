"""Profiles: frozen, typed configuration loaded from TOML and validated on load.

Every key is checked for name, type and range; the first problem stops loading with a
`ProfileError` whose one-line message names the key and what is allowed.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

from lake.layout import check_name as lake_name
from lake.schema import PHASES

PROFILE_DIR = Path(__file__).resolve().parent / "profiles"
# ASCII digits only (`\d` would take Arabic-Indic ones), matched whole with `fullmatch`
SCENARIO_RE = re.compile(r"d([0-9]+)_av([0-9]+)")
METRES_PER_MILE = 1609.344


class ProfileError(ValueError):
    """A profile that cannot be used; the message is one line naming the key and what is allowed."""


SUMO_MAX_SEED = 2**31 - 1
MAX_SEED = SUMO_MAX_SEED - 1_000_000 - 100_000  # the evaluation seeds' offset, the most episodes


def _range(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False) -> dict:
    return {"range": (lo, hi, lo_open, hi_open)}


@dataclass(frozen=True)
class Ring:
    length_m: float = field(default=1000.0, metadata=_range(100.0, 100_000.0))
    lanes: int = field(default=3, metadata=_range(1, 8))
    # a ring of one edge has no junction to close it (netconvert refuses it)
    sections: int = field(default=4, metadata=_range(2, 100))
    speed_limit_mps: float = field(default=40.0, metadata=_range(1.0, 100.0))


@dataclass(frozen=True)
class Vehicles:
    length_m: float = field(default=5.0, metadata=_range(1.0, 30.0))
    min_gap_m: float = field(default=2.5, metadata=_range(0.0, 20.0))
    accel_mps2: float = field(default=2.6, metadata=_range(0.1, 10.0))
    decel_mps2: float = field(default=4.5, metadata=_range(0.1, 15.0))
    hv_max_speed_mps: tuple[float, float] = field(default=(17.5, 25.0), metadata=_range(0.5, 80.0))
    av_max_speed_mps: tuple[float, float] = field(default=(21.0, 30.0), metadata=_range(0.5, 80.0))
    tau_hv_s: float = field(default=1.5, metadata=_range(0.0, 10.0, lo_open=True))
    tau_av_behind_av_s: float = field(default=1.0, metadata=_range(0.0, 10.0, lo_open=True))
    tau_av_behind_hv_s: float = field(default=1.25, metadata=_range(0.0, 10.0, lo_open=True))
    tau_av_no_leader_s: float = field(default=1.25, metadata=_range(0.0, 10.0, lo_open=True))


@dataclass(frozen=True)
class Sim:
    sim_s: float = field(default=1200.0, metadata=_range(1.0, 100_000.0))
    step_s: float = field(default=1.0, metadata=_range(0.0, 10.0, lo_open=True))
    loading_s: float = field(default=100.0, metadata=_range(0.0, 10_000.0))
    insertion_slot_m: float = field(default=10.0, metadata=_range(1.0, 100.0))


@dataclass(frozen=True)
class Eval:
    episodes: int = field(default=10, metadata=_range(1, 100_000))


@dataclass(frozen=True)
class Control:
    """The AVs' decision problem (the MDP the environment poses, whoever learns it): what an AV
    observes, its reward, the actions it may take and how SUMO carries a request out, and the
    LC2013 parameters of the AV vehicle type."""

    # observation
    state_size: int = field(default=200, metadata=_range(9, 10_000))
    sensing_radius_m: float = field(default=100.0, metadata=_range(1.0, 10_000.0))
    state_encoding: str = field(
        default="relative", metadata={"choices": ("relative", "absolute", "lanes")}
    )
    speed_scale_mps: float = field(default=30.0, metadata=_range(0.0, 100.0, lo_open=True))
    # reward
    w_speed: float = field(default=0.1, metadata=_range(0.0, 100.0))
    w_lane_change: float = field(default=1.0, metadata=_range(0.0, 1000.0))
    # an experiment's lever, not the paper's (0: the paper's self-interested AV): the weight of
    # the speed of the vehicle behind the AV in its lane, MOBIL's politeness in reward form
    w_follower: float = field(default=0.0, metadata=_range(0.0, 100.0))
    # actions: the AVs' lane-change mode from the end of the loading period, how long a request
    # stays pending, and whether a change SUMO would refuse is masked out of the actions
    lane_change_mode: int = field(default=768, metadata=_range(0, 4095))
    request_s: float = field(default=0.5, metadata=_range(0.0, 60.0, lo_open=True))
    mask_unsafe_changes: bool = True
    # the lane seeker (the `seek` comparator): it asks for the adjacent lane whose nearest
    # vehicle ahead is faster than its own lane's by more than this
    seek_gain_mps: float = field(default=1.0, metadata=_range(0.0, 100.0))
    # the AV vType's LC2013 parameters (SUMO's defaults; they act in every phase, the
    # baseline's included); lookahead 0 leaves SUMO's own strategic lookahead
    av_lc_assertive: float = field(default=1.0, metadata=_range(0.0, 100.0, lo_open=True))
    av_lc_cooperative: float = field(default=1.0, metadata=_range(0.0, 1.0))
    av_lc_speed_gain: float = field(default=1.0, metadata=_range(0.0, 100.0))
    av_lc_strategic_lookahead_m: float = field(default=0.0, metadata=_range(0.0, 100_000.0))


# The keys that moved from [dqn] to [control] (the decision problem's own section): an old
# profile naming one under [dqn] is refused with the new place, neither ignored nor moved.
MOVED_TO_CONTROL = (
    "state_size", "sensing_radius_m", "state_encoding", "speed_scale_mps", "w_speed",
    "w_lane_change", "lane_change_mode", "mask_unsafe_changes",
)  # fmt: skip


@dataclass(frozen=True)
class Dqn:
    """The learner of the built-in agents: network, optimiser, replay, exploration and update
    schedule (paper values where it gives them)."""

    hidden: tuple[int, ...] = field(default=(256, 128, 64), metadata=_range(1, 4096))
    dueling: bool = False
    double: bool = False
    gamma: float = field(default=0.99, metadata=_range(0.0, 1.0, hi_open=True))
    batch_size: int = field(default=64, metadata=_range(1, 65_536))
    buffer_size: int = field(default=1_000_000, metadata=_range(1, 10_000_000))
    target_sync_updates: int = field(default=500, metadata=_range(1, 10_000_000))
    train_every_steps: int = field(default=1, metadata=_range(1, 10_000))
    learning_rate: float = field(default=1e-3, metadata=_range(0.0, 1.0, lo_open=True))
    lr_decay: float = field(default=0.99, metadata=_range(0.0, 1.0, lo_open=True))
    lr_decay_every_episodes: int = field(default=20, metadata=_range(1, 999_999))
    epsilon_start: float = field(default=1.0, metadata=_range(0.0, 1.0))
    epsilon_end: float = field(default=0.01, metadata=_range(0.0, 1.0))
    epsilon_decay_episodes: float = field(default=300.0, metadata=_range(0.0, 1e9, lo_open=True))
    torch_threads: int = field(default=1, metadata=_range(1, 256))


@dataclass(frozen=True)
class Train:
    episodes: int = field(default=2000, metadata=_range(1, 999_999))
    warmup_episodes: int = field(default=30, metadata=_range(0, 999_999))
    sim_s: float = field(default=1200.0, metadata=_range(1.0, 100_000.0))
    # simulations of the scenario that feed its learner, in synchronous rounds (1: serial)
    actors: int = field(default=1, metadata=_range(1, 1024))
    # TensorBoard event files of the training beside the run (a view of the lake's records;
    # `collect run --no-tensorboard` also turns them off)
    tensorboard: bool = True


@dataclass(frozen=True)
class Idm:
    """Single-class rings (all HV `_av0`, all AV `_av100`) run as baseline episodes beside the
    profile's scenarios: the simulated speed-density points against which `queries summary`
    checks the game's IDM nominal speeds (in the same run)."""

    scenarios: tuple[str, ...] = field(default=(), metadata={"may_be_empty": True})
    episodes: int = field(default=1, metadata=_range(1, 100_000))


@dataclass(frozen=True)
class Lake:
    compression_level: int = field(default=3, metadata=_range(1, 22))
    row_group_rows: int = field(default=65_536, metadata=_range(1_000, 10_000_000))


FLEET_POLICIES = ("dqn", "keep", "random", "seek")


@dataclass(frozen=True)
class Fleet:
    """One fleet of a scenario's AVs (a `[[fleets]]` table): its share of the AVs and the policy
    they drive by in `train` and `eval`; a `dqn` fleet learns its own network and replay buffer,
    or those of the dqn fleet it names in `shares_network_with`. The comparator phases (`keep`,
    `random`) drive every AV by the comparator, whatever its fleet."""

    name: str
    share: float = field(metadata=_range(0.0, 1.0, lo_open=True))
    policy: str = field(default="dqn", metadata={"choices": FLEET_POLICIES})
    shares_network_with: str = ""

    @property
    def network(self) -> str | None:
        """The fleet whose network it drives and trains by (its own name if none is shared);
        None where it drives without a network (`keep`, `random`)."""
        if self.policy != "dqn":
            return None
        return self.shares_network_with or self.name


# A profile without `[[fleets]]`: every AV in one dqn fleet, which is today's shared DQN (no draw
# of fleets, so its lake is hash for hash the one before fleets existed).
ONE_FLEET = Fleet(name="all", share=1.0)


@dataclass(frozen=True)
class Profile:
    name: str
    scenarios: tuple[str, ...]
    description: str = ""
    # every episode's seed (up to seed + 1_000_000 + 100_000 evaluation episodes,
    # `collect.seeds`) stays within SUMO's --seed range, 0 to 2**31 - 1
    seed: int = field(default=20_250_000, metadata=_range(0, MAX_SEED))
    phases: tuple[str, ...] = field(default=("baseline",), metadata={"choices": PHASES})
    ring: Ring = Ring()
    vehicles: Vehicles = Vehicles()
    sim: Sim = Sim()
    eval: Eval = Eval()
    train: Train = Train()
    control: Control = Control()
    dqn: Dqn = Dqn()
    idm: Idm = Idm()
    lake: Lake = Lake()
    fleets: tuple[Fleet, ...] = field(default=(), metadata={"may_be_empty": True})

    def av_fleets(self) -> tuple[Fleet, ...]:
        """The fleets the AVs are split into: the declared ones, or the one fleet of them all."""
        return self.fleets or (ONE_FLEET,)

    def networks(self) -> tuple[str, ...]:
        """The fleets that own a network (dqn fleets sharing none), in declaration order."""
        return tuple(f.name for f in self.av_fleets() if f.network == f.name)

    def n_steps(self, phase: str = "eval") -> int:
        """Steps of an episode of `phase` (training episodes may be shorter)."""
        return round(self.episode_s(phase) / self.sim.step_s)

    def episode_s(self, phase: str) -> float:
        return self.train.sim_s if phase == "train" else self.sim.sim_s

    def to_dict(self) -> dict[str, Any]:
        snapshot = dataclasses.asdict(self)
        if not self.fleets:  # so that a profile without fleets keeps the snapshot it had before
            del snapshot["fleets"]
        if self.train.tensorboard:  # the default: the snapshot as before the key existed
            del snapshot["train"]["tensorboard"]
        return snapshot

    def with_overrides(self, **changes: Any) -> Profile:
        profile = dataclasses.replace(self, **changes)
        _check_profile(profile)
        return profile


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is tuple:
        inner = get_args(tp)[0]
        return f"a list of {_type_name(inner)}s"
    return {int: "an integer", float: "a number", str: "a string", bool: "true or false"}.get(
        tp, getattr(tp, "__name__", str(tp))
    )


def _convert_scalar(value: Any, tp: Any, key: str) -> Any:
    if tp is float and isinstance(value, int | float) and not isinstance(value, bool):
        if not math.isfinite(value):
            raise ProfileError(f"{key} = {value!r}: must be a finite number")
        return float(value)
    if tp is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if tp is str and isinstance(value, str):
        return value
    if tp is bool and isinstance(value, bool):
        return value
    raise ProfileError(f"{key} = {value!r}: must be {_type_name(tp)}")


def _check_range(value: Any, meta: dict, key: str) -> None:
    if "range" in meta:
        lo, hi, lo_open, hi_open = meta["range"]
        below = value <= lo if lo_open else value < lo
        above = value >= hi if hi_open else value > hi
        if below or above:
            span = f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
            raise ProfileError(f"{key} = {value!r}: must be in {span}")
    if "choices" in meta and value not in meta["choices"]:
        raise ProfileError(f"{key} = {value!r}: must be one of {', '.join(meta['choices'])}")


@functools.cache
def _field_types(cls: type) -> dict[str, Any]:
    return get_type_hints(cls)


def _convert(value: Any, f: dataclasses.Field, tp: Any, key: str) -> Any:
    meta = dict(f.metadata)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ProfileError(f"[{key}]: must be a table")
        return _build(tp, value, key + ".")
    if get_origin(tp) is tuple and dataclasses.is_dataclass(get_args(tp)[0]):  # [[tables]]
        if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
            raise ProfileError(f"{key}: must be an array of tables ([[{key}]])")
        return tuple(_build(get_args(tp)[0], v, f"{key}[{i}].") for i, v in enumerate(value))
    if get_origin(tp) is tuple:
        args = get_args(tp)
        if not isinstance(value, list):
            raise ProfileError(f"{key} = {value!r}: must be {_type_name(tp)}")
        if args[-1] is not Ellipsis:  # a fixed-size pair such as [lo, hi]
            if len(value) != len(args):
                raise ProfileError(f"{key} = {value!r}: must be a list of {len(args)} numbers")
            items = tuple(_convert_scalar(v, a, key) for v, a in zip(value, args, strict=True))
            if not items[0] < items[1]:
                raise ProfileError(f"{key} = {value!r}: must be [low, high] with low < high")
        else:
            items = tuple(_convert_scalar(v, args[0], key) for v in value)
            if not items and not meta.get("may_be_empty"):
                raise ProfileError(f"{key} = []: must not be empty")
        for item in items:
            _check_range(item, meta, key)
        return items
    converted = _convert_scalar(value, tp, key)
    _check_range(converted, meta, key)
    return converted


def _build(cls: type, data: dict[str, Any], prefix: str = "") -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if cls is Dqn:
        for key in data:
            if key in MOVED_TO_CONTROL:
                raise ProfileError(
                    f"dqn.{key}: moved to [control] (the decision problem's section); "
                    f"write it as control.{key}"
                )
    for key in data:
        if key not in fields:
            raise ProfileError(f"{prefix}{key}: unknown key; allowed: {', '.join(sorted(fields))}")
    kwargs = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _convert(data[name], f, _field_types(cls)[name], prefix + name)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ProfileError(f"{prefix}{name}: missing (required)")
    return cls(**kwargs)


def check_name(name: str, what: str) -> str:
    """`name` if it can name a profile or run (it becomes a folder name, by the lake's rule);
    else ProfileError."""
    try:
        return lake_name(what, name)
    except ValueError as e:
        raise ProfileError(str(e)) from None


def parse_scenario(name: str) -> tuple[int, int]:
    """(density [veh/mile/lane], AV share [%]) of a scenario name such as `d40_av50`."""
    m = SCENARIO_RE.fullmatch(name)
    if not m or not (1 <= int(m[1]) <= 300) or not (0 <= int(m[2]) <= 100):
        raise ProfileError(
            f"scenario {name!r}: must be d<density 1-300 veh/mile/lane>_av<AV percent 0-100>, "
            "e.g. d40_av50"
        )
    return int(m[1]), int(m[2])


def vehicle_counts(
    density_vpm_lane: int, av_percent: int, lanes: int, length_m: float
) -> tuple[int, int]:
    """(N, N_AV): N = round(density · lanes · length / mile), N_AV = round(N · share).

    Rounding is half up (32.5 AVs become 33), not Python's half-to-even.
    """
    n = math.floor(density_vpm_lane * lanes * length_m / METRES_PER_MILE + 0.5)
    return n, math.floor(n * av_percent / 100 + 0.5)


def fleet_counts(n_av: int, shares: tuple[float, ...]) -> tuple[int, ...]:
    """AVs per fleet: n_av split by `shares` (summing to 1) with the largest remainders, a tie
    to the fleet declared first, so that the counts add up to n_av (3 AVs at 0.5/0.5: 2, 1)."""
    quotas = [round(n_av * s, 9) for s in shares]  # 9 places: 0.29 · 100 is 29, not 28.99...
    counts = [math.floor(q) for q in quotas]
    by_remainder = sorted(range(len(shares)), key=lambda k: (counts[k] - quotas[k], k))
    for k in by_remainder[: n_av - sum(counts)]:
        counts[k] += 1
    return tuple(counts)


def _check_fleets(fleets: tuple[Fleet, ...]) -> None:
    names = [f.name for f in fleets]
    for i, fleet in enumerate(fleets):
        check_name(fleet.name, f"fleets[{i}].name")
        if fleet.name in names[:i]:
            raise ProfileError(f"fleets[{i}].name = {fleet.name!r}: must not repeat a fleet name")
    total = sum(f.share for f in fleets)
    if abs(total - 1.0) > 1e-9:
        shares = " + ".join(f"{f.share:g}" for f in fleets)
        raise ProfileError(f"fleets: shares {shares} = {total:g}: must add up to 1")
    if not any(f.policy == "dqn" for f in fleets):
        raise ProfileError('fleets: no fleet has policy = "dqn": at least one must')
    owners = {f.name for f in fleets if f.policy == "dqn" and not f.shares_network_with}
    for i, fleet in enumerate(fleets):
        other = fleet.shares_network_with
        if not other:
            continue
        key = f"fleets[{i}].shares_network_with = {other!r}"
        if fleet.policy != "dqn":
            raise ProfileError(f'{key}: only a fleet of policy = "dqn" has a network to share')
        if other not in owners or other == fleet.name:
            allowed = ", ".join(sorted(owners - {fleet.name})) or "none"
            raise ProfileError(
                f'{key}: must name another dqn fleet with a network of its own ({allowed}) or be ""'
            )


def _check_profile(p: Profile) -> None:
    check_name(p.name, "name")
    if not p.scenarios:
        raise ProfileError("scenarios = []: must name at least one scenario, e.g. d40_av50")
    if len(set(p.scenarios)) != len(p.scenarios):
        raise ProfileError(f"scenarios = {list(p.scenarios)}: must not repeat a scenario")
    if len(set(p.phases)) != len(p.phases):
        raise ProfileError(f"phases = {list(p.phases)}: must not repeat a phase")
    steps = p.sim.sim_s / p.sim.step_s
    if abs(steps - round(steps)) > 1e-9:
        raise ProfileError(f"sim.sim_s = {p.sim.sim_s}: must be a whole number of sim.step_s")
    if not p.sim.loading_s < p.sim.sim_s:
        raise ProfileError(f"sim.loading_s = {p.sim.loading_s}: must be less than sim.sim_s")
    if not p.sim.loading_s < p.train.sim_s:
        raise ProfileError(f"train.sim_s = {p.train.sim_s}: must be more than sim.loading_s")
    steps = p.train.sim_s / p.sim.step_s
    if abs(steps - round(steps)) > 1e-9:
        raise ProfileError(f"train.sim_s = {p.train.sim_s}: must be a whole number of sim.step_s")
    if p.train.warmup_episodes >= p.train.episodes:
        raise ProfileError(
            f"train.warmup_episodes = {p.train.warmup_episodes}: must be less than train.episodes"
        )
    if p.dqn.epsilon_end > p.dqn.epsilon_start:
        raise ProfileError(
            f"dqn.epsilon_end = {p.dqn.epsilon_end}: must not exceed dqn.epsilon_start"
        )
    need = p.vehicles.length_m + p.vehicles.min_gap_m + 0.5
    if p.sim.insertion_slot_m < need:
        raise ProfileError(
            f"sim.insertion_slot_m = {p.sim.insertion_slot_m}: must be at least vehicle length + "
            f"min gap + 0.5 m = {need}"
        )
    for name in p.idm.scenarios:
        if parse_scenario(name)[1] not in (0, 100):
            raise ProfileError(f"idm.scenarios: {name!r} must be single-class (_av0 or _av100)")
        if name in p.scenarios:
            raise ProfileError(f"idm.scenarios: {name!r} is already one of scenarios")
    if len(set(p.idm.scenarios)) != len(p.idm.scenarios):
        raise ProfileError(f"idm.scenarios = {list(p.idm.scenarios)}: must not repeat a scenario")
    if p.fleets:
        _check_fleets(p.fleets)
    slots = int(p.ring.length_m // p.sim.insertion_slot_m) * p.ring.lanes
    for name in (*p.scenarios, *p.idm.scenarios):
        density, share = parse_scenario(name)
        n, _ = vehicle_counts(density, share, p.ring.lanes, p.ring.length_m)
        if n > slots:
            raise ProfileError(
                f"scenario {name!r}: {n} vehicles exceed the {slots} insertion slots of the ring; "
                "lower the density or sim.insertion_slot_m"
            )


SETTINGS_KEY = "settings"  # a run snapshot's list of the `--set` settings it was collected with


def _setting(text: str) -> tuple[list[str], Any]:
    """(key path, value) of one `section.key=value` (or `key=value`) setting; the value is read
    as a TOML value (`200`, `0.5`, `true`, `[1, 2]`, `"x"`), a bare word as a string."""
    key, sep, raw = text.partition("=")
    path = key.strip().split(".")
    if not sep or not all(path) or len(path) > 2 or not raw.strip():
        raise ProfileError(
            f"--set {text!r}: must be section.key=value (or key=value), e.g. sim.sim_s=300"
        )
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # a bare word: `control.state_encoding=lanes`
    return path, value


def apply_settings(data: dict[str, Any], settings: tuple[str, ...] | list[str]) -> dict[str, Any]:
    """The profile's TOML data with each `--set` setting put in (a copy; checked on building)."""
    data = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    for text in settings:
        path, value = _setting(text)
        if path[0] == "fleets":
            raise ProfileError(f"--set {text!r}: fleets are [[fleets]] tables; set them in a TOML")
        if len(path) == 1:
            data[path[0]] = value
            continue
        section = data.setdefault(path[0], {})
        if not isinstance(section, dict):
            raise ProfileError(f"--set {text!r}: {path[0]} is not a section ([{path[0]}])")
        section[path[1]] = value
    return data


def load_profile(spec: str | Path, settings: tuple[str, ...] | list[str] = ()) -> Profile:
    """Load a profile by name (`smoke`, `demo`, `paper`) or from a TOML file path, with the
    `--set` `settings` (`section.key=value`) applied over its keys and checked like them."""
    path = Path(spec)
    if path.suffix != ".toml":
        path = PROFILE_DIR / f"{spec}.toml"
        if not path.exists():
            names = ", ".join(sorted(p.stem for p in PROFILE_DIR.glob("*.toml")))
            raise ProfileError(
                f"profile {spec!r}: no such profile; allowed: {names} or a .toml file"
            )
    if not path.exists():
        raise ProfileError(f"profile {str(spec)!r}: file not found")
    if path.is_dir():
        raise ProfileError(f"profile {str(spec)!r}: a directory; allowed: a TOML file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as e:
        raise ProfileError(
            f"profile {path.name}: byte {e.object[e.start]:#04x} at offset {e.start} is not "
            "UTF-8; allowed: a UTF-8 text file (TOML's encoding)"
        ) from None
    except OSError as e:
        raise ProfileError(f"profile {str(spec)!r}: cannot be read ({e.strerror or e})") from None
    except tomllib.TOMLDecodeError as e:
        raise ProfileError(f"profile {path.name}: not valid TOML ({e})") from None
    try:
        profile = _build(Profile, data)
        _check_profile(profile)
    except ProfileError as e:
        raise ProfileError(f"profile {path.name}: {e}") from None
    if not settings:
        return profile
    try:
        profile = _build(Profile, apply_settings(data, settings))
        _check_profile(profile)
    except ProfileError as e:
        message = str(e)
        if message.startswith("--set"):
            raise
        named = [t for t in settings if message.startswith(t.partition("=")[0].strip())]
        raise ProfileError(f"--set {', '.join(named or settings)}: {message}") from None
    return profile


def profile_from_dict(data: dict[str, Any]) -> Profile:
    """A profile from its snapshot (`Profile.to_dict()`, as a run's run.json keeps it; the
    `policy` an environment run names beside it and the `settings` of `--set`, whose values
    the snapshot already holds, are not profile settings)."""
    keys = (SETTINGS_KEY, "policy")  # beside the profile in a snapshot, not settings of it
    profile = _build(Profile, {k: v for k, v in data.items() if k not in keys})
    _check_profile(profile)
    return profile
