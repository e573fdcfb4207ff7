"""The lake contract: one Arrow schema per table, the one source of truth for writers and tests."""

from __future__ import annotations

from dataclasses import dataclass

import pyarrow as pa

from lake.layout import NETWORK_FILE, PARTITION_KEYS, TABLES, lake_root

CLASSES = ("AV", "HV")  # the dictionary of `cls`, in this order (codes 0 and 1)
PHASES = ("baseline", "train", "eval", "keep", "random", "seek")
# the phases whose AVs drive by a policy that needs no training (the DQN's comparators)
COMPARATOR_PHASES = ("keep", "random", "seek")

CLS_TYPE = pa.dictionary(pa.int8(), pa.string())
FLEET_TYPE = pa.dictionary(pa.int8(), pa.string())  # a run's fleet names

STEPS = pa.schema(
    [
        pa.field("episode", pa.int32(), nullable=False),
        pa.field("t", pa.float32(), nullable=False),
        pa.field("veh", pa.int32(), nullable=False),
        pa.field("cls", CLS_TYPE, nullable=False),
        pa.field("lane", pa.int8(), nullable=False),
        pa.field("pos_m", pa.float32(), nullable=False),
        pa.field("x_m", pa.float32(), nullable=False),
        pa.field("y_m", pa.float32(), nullable=False),
        pa.field("speed_mps", pa.float32(), nullable=False),
        pa.field("leader", pa.int32()),
        pa.field("gap_m", pa.float32()),
        pa.field("tau_s", pa.float32(), nullable=False),
        pa.field("lane_change", pa.int8(), nullable=False),
        pa.field("action", pa.int8()),
        pa.field("could_left", pa.bool_()),
        pa.field("could_right", pa.bool_()),
        pa.field("reward", pa.float32()),
    ]
)

VEHICLES = pa.schema(
    [
        pa.field("episode", pa.int32(), nullable=False),
        pa.field("veh", pa.int32(), nullable=False),
        pa.field("veh_id", pa.string(), nullable=False),
        pa.field("cls", CLS_TYPE, nullable=False),
        pa.field("max_speed_mps", pa.float32(), nullable=False),
        pa.field("depart_lane", pa.int8(), nullable=False),
        pa.field("depart_pos_m", pa.float32(), nullable=False),
        pa.field("fleet", FLEET_TYPE),
    ]
)

EPISODES = pa.schema(
    [
        pa.field("episode", pa.int32(), nullable=False),
        pa.field("seed", pa.int64(), nullable=False),
        pa.field("sim_s", pa.float32(), nullable=False),
        pa.field("step_s", pa.float32(), nullable=False),
        pa.field("n_vehicles", pa.int32(), nullable=False),
        pa.field("n_av", pa.int32(), nullable=False),
        pa.field("rows", pa.int64(), nullable=False),
        pa.field("total_reward", pa.float64()),
        pa.field("mean_loss", pa.float64()),
        pa.field("epsilon", pa.float64()),
        pa.field("learning_rate", pa.float64()),
        pa.field("lane_changes", pa.int64(), nullable=False),
        pa.field("wall_s", pa.float64(), nullable=False),
        pa.field("steps_sha256", pa.string(), nullable=False),
        pa.field("checkpoint", pa.string()),
    ]
)

SCHEMAS = {"steps": STEPS, "vehicles": VEHICLES, "episodes": EPISODES}

# The `runs` view of the catalog: one row per run, read from `runs/run=<run>/run.json`
# (not a Parquet table: the catalog builds it, and this schema is what it gives).
RUNS = pa.schema(
    [
        pa.field("run", pa.string(), nullable=False),
        pa.field("code_version", pa.string()),
        pa.field("created_at", pa.timestamp("us", tz="UTC")),
        pa.field("profile", pa.json_()),
        pa.field("network_file", pa.string()),
    ]
)


@dataclass(frozen=True)
class Column:
    """What a column holds: its unit ("" when it has none) and its meaning, in one sentence."""

    unit: str
    meaning: str


# The column dictionary: every column of every table, beside the schemas above (which give name,
# type and nullability). `docs/columns.md` is rendered from it (`python -m viz columns`), and a
# test checks that each schema and its dictionary name the same columns in the same order.
COLUMNS: dict[str, dict[str, Column]] = {
    "steps": {
        "episode": Column("", "episode number within (run, phase, scenario), from 0"),
        "t": Column(
            "s",
            "simulation time at the end of the step; rows run from t = step_s to t = sim_s, "
            "the loading period included",
        ),
        "veh": Column(
            "", "vehicle index within the episode, 0 .. n_vehicles - 1 (join key to `vehicles`)"
        ),
        "cls": Column("", "vehicle class: `AV` (autonomous) or `HV` (human-driven)"),
        "lane": Column("", "lane index: 0 = rightmost (outermost), lanes - 1 = leftmost"),
        "pos_m": Column(
            "m", "distance of the front bumper along the ring from its origin, in [0, ring length)"
        ),
        "x_m": Column(
            "m", "x of the front bumper in SUMO network coordinates (on the lane centre)"
        ),
        "y_m": Column(
            "m", "y of the front bumper in SUMO network coordinates (on the lane centre)"
        ),
        "speed_mps": Column("m/s", "speed at t"),
        "leader": Column(
            "",
            "`veh` of the next vehicle ahead in the same lane around the ring; null when the "
            "vehicle is alone in its lane",
        ),
        "gap_m": Column(
            "m",
            "bumper-to-bumper gap to the leader (leader's back minus own front); null without "
            "a leader",
        ),
        "tau_s": Column(
            "s",
            "desired time headway (IDM T) set after this step and in force for the next; an AV's "
            "depends on its leader's class",
        ),
        "lane_change": Column(
            "", "lane change completed in the step ending at t: +1 left, -1 right, 0 none"
        ),
        "action": Column(
            "",
            "action chosen at t (0 keep, 1 left, 2 right) by the phase's AV policy (DQN, keep, "
            "random); null where no policy acts (HVs, baseline AVs, t < loading_s)",
        ),
        "could_left": Column(
            "",
            "whether left was a possible action at t: a lane exists to the left and, with "
            "control.mask_unsafe_changes, SUMO would carry the change out "
            "(vehicle.couldChangeLane); "
            "null where no policy acts",
        ),
        "could_right": Column(
            "", "whether right was a possible action at t, as could_left; null where no policy acts"
        ),
        "reward": Column(
            "",
            "DQN reward R(t) = w_speed u - w_lane_change I of the AV at t (also under keep and "
            "random); null where no policy acts",
        ),
    },
    "vehicles": {
        "episode": Column("", "episode number within (run, phase, scenario)"),
        "veh": Column("", "vehicle index within the episode (join key to `steps`)"),
        "veh_id": Column("", "the vehicle's SUMO id"),
        "cls": Column("", "vehicle class: `AV` or `HV`"),
        "max_speed_mps": Column(
            "m/s", "maximum speed drawn for the vehicle (HV U[17.5, 25], AV U[21, 30] m/s)"
        ),
        "depart_lane": Column("", "lane the vehicle was inserted on at t = 0"),
        "depart_pos_m": Column("m", "position along the ring it was inserted at, at t = 0"),
        "fleet": Column(
            "",
            "the AV's fleet (a `[[fleets]]` name of the run's profile, drawn from the episode's "
            "seed; `all` where the profile declares none), the same in every phase of a seed; "
            "null for HVs",
        ),
    },
    "episodes": {
        "episode": Column("", "episode number within (run, phase, scenario)"),
        "seed": Column(
            "",
            "the episode's seed (numpy draws and SUMO's --seed); an eval episode shares it with "
            "its baseline, keep and random twins",
        ),
        "sim_s": Column("s", "simulated length of the episode"),
        "step_s": Column("s", "simulation step length"),
        "n_vehicles": Column("", "vehicles on the ring"),
        "n_av": Column("", "AVs among them"),
        "rows": Column("", "rows of the episode in `steps` (n_vehicles x sim_s / step_s)"),
        "total_reward": Column(
            "",
            "sum of the DQN rewards over the episode's AVs and steps (train, eval, keep, random); "
            "null in baseline",
        ),
        "mean_loss": Column(
            "", "mean Huber TD loss of the episode's updates; null without updates"
        ),
        "epsilon": Column("", "exploration rate of the episode (0 in eval); null without a DQN"),
        "learning_rate": Column(
            "", "Adam's learning rate in the episode; null where the network does not learn"
        ),
        "lane_changes": Column(
            "", "lane changes completed in the episode, all vehicles, all steps"
        ),
        "wall_s": Column("s", "wall-clock time to simulate and write the episode"),
        "steps_sha256": Column(
            "", "SHA-256 of the episode's steps content, column by column (values, then validity)"
        ),
        "checkpoint": Column(
            "",
            "the DQN checkpoint an eval episode ran with, relative to the lake root; null "
            "elsewhere",
        ),
    },
    "runs": {
        "run": Column("", "the run's name (the profile's, or `--run NAME`)"),
        "code_version": Column("", "git commit of the code that collected the run"),
        "created_at": Column("", "when the run was first collected (UTC)"),
        "profile": Column("", "the run's profile snapshot, as JSON (every setting it ran with)"),
        "network_file": Column(
            "", "path of the SUMO network the run drove on (`runs/run=<run>/ring.net.xml`)"
        ),
    },
}

# The hive partition keys: a column of every Parquet-backed view, a folder level on disk.
PARTITIONS: dict[str, Column] = {
    "run": Column("", "one collection: the profile's name, or `--run NAME`"),
    "phase": Column(
        "",
        "`baseline` (no control: AVs under LC2013 like HVs), `train` (DQN learning), `eval` "
        "(the trained DQN, greedy), or a comparator on the same seeds as `eval`, AVs under the "
        "DQN's lane-change mode: `keep` (never change lane) or `random` (a uniformly random "
        "possible action each step)",
    ),
    "scenario": Column(
        "", "`d<density>_av<AV share>`: density in veh/mile/lane, AV share in % (e.g. d40_av75)"
    ),
}


DUCKDB_TYPES = {
    pa.bool_(): "BOOLEAN",
    pa.int8(): "TINYINT",
    pa.int32(): "INTEGER",
    pa.int64(): "BIGINT",
    pa.float32(): "FLOAT",
    pa.float64(): "DOUBLE",
    pa.string(): "VARCHAR",
    pa.json_(): "JSON",
    pa.timestamp("us", tz="UTC"): "TIMESTAMPTZ",
}


def duckdb_type(t: pa.DataType) -> str:
    """The type a catalog view gives an Arrow column (a dictionary of strings is a VARCHAR)."""
    return DUCKDB_TYPES[t.value_type if pa.types.is_dictionary(t) else t]


__all__ = [
    "CLASSES", "COLUMNS", "COMPARATOR_PHASES", "DUCKDB_TYPES", "EPISODES", "NETWORK_FILE",
    "PARTITION_KEYS", "PARTITIONS", "PHASES", "RUNS", "SCHEMAS", "STEPS", "TABLES", "VEHICLES",
    "Column",
    "duckdb_type", "lake_root",
]  # fmt: skip
