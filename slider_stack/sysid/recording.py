"""A sysid recording: joint commands and measured responses at the motor rate; validation, parquet and MCAP I/O.

Convention (the motor loop's): at tick k the controller reads the state ``q[k], qd[k]`` and then sends
``cmd_q[k], cmd_qd[k]``, held until tick k+1. Joint-space SI units (rad, m, rad/s, m/s), description order.
Parquet columns: ``t``, ``cmd_q.<joint>``, ``cmd_qd.<joint>``, ``q.<joint>``, ``qd.<joint>``; the schema
metadata key ``slider_sysid`` holds JSON with ``driven`` (the excited joints) and ``source``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from slider_stack.robot.description import RobotDescription

Series = np.ndarray  # (T,) float64
Table = np.ndarray  # (T, J) float64, J = len(joints)

FORMAT_VERSION = 1
_COLUMNS = ("cmd_q", "cmd_qd", "q", "qd")


class RecordingError(ValueError):
    """A recording cannot be fitted as it is (missing samples, unknown joints, NaN, no excitation)."""


@dataclass(frozen=True)
class Recording:
    """Commands and responses of ``joints`` (a subset of the description's, its order) at uniform ticks."""

    t: Series
    joints: tuple[str, ...]
    cmd_q: Table
    cmd_qd: Table
    q: Table
    qd: Table
    driven: tuple[str, ...] = ()
    meta: Mapping[str, Any] = field(default_factory=dict)

    @property
    def dt(self) -> float:
        """Tick period (s)."""
        return float(np.median(np.diff(self.t)))

    @property
    def n(self) -> int:
        """Number of ticks."""
        return int(self.t.shape[0])

    def column(self, name: str) -> int:
        """Column of joint ``name``; RecordingError names the recorded joints."""
        if name not in self.joints:
            raise RecordingError(f"joint {name!r} is not in the recording; it has {self.joints}")
        return self.joints.index(name)


def validate(rec: Recording, desc: RobotDescription, rate_tol: float = 0.02) -> Recording:
    """Check names, shapes, finiteness and uniform sampling; return ``rec`` or raise RecordingError saying why."""
    unknown = [j for j in rec.joints if j not in desc.joint_names]
    if unknown:
        raise RecordingError(f"recording: unknown joint(s) {unknown}; the description's joints are "
                             f"{desc.joint_names} (wrong --robot, or a renamed joint?)")
    if len(set(rec.joints)) != len(rec.joints):
        raise RecordingError(f"recording: duplicate joint names in {rec.joints}")
    order = [desc.joint_names.index(j) for j in rec.joints]
    if order != sorted(order):
        raise RecordingError(f"recording: joints must be in the description's order, got {rec.joints}")
    bad_driven = [j for j in rec.driven if j not in rec.joints]
    if bad_driven:
        raise RecordingError(f"recording: driven joint(s) {bad_driven} are not recorded joints {rec.joints}")
    t = np.asarray(rec.t)
    if t.ndim != 1 or t.shape[0] < 10:
        raise RecordingError(f"recording: need a 1-D time column of at least 10 samples, got shape {t.shape}")
    shape = (t.shape[0], len(rec.joints))
    for name in _COLUMNS:
        arr = getattr(rec, name)
        if arr.shape != shape:
            raise RecordingError(f"recording: {name} has shape {arr.shape}, expected {shape} (ticks, joints)")
        nan = ~np.isfinite(arr)
        if nan.any():
            k, j = np.argwhere(nan)[0]
            raise RecordingError(f"recording: missing samples: {int(nan.sum())} non-finite value(s) in {name}, "
                                 f"first at t={t[k]:.3f} s, joint {rec.joints[j]}; re-record or cut the segment")
    if not np.isfinite(t).all():
        raise RecordingError("recording: missing samples: the time column holds NaN/inf")
    dt = np.diff(t)
    if (dt <= 0).any():
        k = int(np.argmax(dt <= 0))
        raise RecordingError(f"recording: time is not strictly increasing at t={t[k]:.4f} s (sample {k + 1})")
    period = float(np.median(dt))
    gaps = np.flatnonzero(np.abs(dt - period) > rate_tol * period)
    if gaps.size:
        k = int(gaps[0])
        raise RecordingError(f"recording: missing samples: {gaps.size} irregular interval(s), first between "
                             f"t={t[k]:.4f} and {t[k + 1]:.4f} s ({dt[k] * 1e3:.1f} ms, expected {period * 1e3:.1f} "
                             f"ms); the fit needs every tick, so re-record or cut the recording before the gap")
    return rec


def save_parquet(rec: Recording, path: str | Path) -> Path:
    """Write ``rec`` as parquet (columns in the module docstring); returns the path."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols: dict[str, np.ndarray] = {"t": np.asarray(rec.t, np.float64)}
    for name in _COLUMNS:
        arr = getattr(rec, name)
        for j, joint in enumerate(rec.joints):
            cols[f"{name}.{joint}"] = np.asarray(arr[:, j], np.float64)
    meta = {"version": FORMAT_VERSION, "joints": list(rec.joints), "driven": list(rec.driven),
            "meta": dict(rec.meta)}
    table = pa.table(cols).replace_schema_metadata({"slider_sysid": json.dumps(meta)})
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, p)
    return p


def load_parquet(path: str | Path) -> Recording:
    """Read a recording written by save_parquet (or any parquet with those columns); RecordingError if malformed."""
    import pyarrow.parquet as pq

    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"recording {p} does not exist")
    try:
        table = pq.read_table(p)
    except Exception as e:  # pyarrow raises several types for a broken file
        raise RecordingError(f"{p}: not a readable parquet file: {e}") from e
    names = table.column_names
    if "t" not in names:
        raise RecordingError(f"{p}: no 't' column; columns are {names}")
    raw_meta = (table.schema.metadata or {}).get(b"slider_sysid")
    meta = json.loads(raw_meta) if raw_meta else {}
    joints = tuple(meta.get("joints") or [c.split(".", 1)[1] for c in names if c.startswith("q.")])
    arrays: dict[str, np.ndarray] = {}
    for col in _COLUMNS:
        missing = [f"{col}.{j}" for j in joints if f"{col}.{j}" not in names]
        if missing and col == "cmd_qd":  # a recording without velocity targets commanded zero
            arrays[col] = np.zeros((table.num_rows, len(joints)))
            continue
        if missing:
            raise RecordingError(f"{p}: missing column(s) {missing}")
        arrays[col] = np.stack([table.column(f"{col}.{j}").to_numpy(zero_copy_only=False).astype(np.float64)
                                for j in joints], axis=1) if joints else np.zeros((table.num_rows, 0))
    return Recording(t=table.column("t").to_numpy(zero_copy_only=False).astype(np.float64), joints=joints,
                     driven=tuple(meta.get("driven", ())), meta=meta.get("meta", {}), **arrays)


def load(path: str | Path) -> Recording:
    """A recording from parquet (``.parquet``) or from the node-graph recorder's MCAP (``.mcap``)."""
    p = Path(path)
    if p.suffix == ".mcap":
        return load_mcap(p)
    return load_parquet(p)


def select(rec: Recording, joints: Sequence[str]) -> Recording:
    """The recording restricted to ``joints`` (kept in the recording's order)."""
    cols = [rec.column(j) for j in rec.joints if j in joints]
    names = tuple(rec.joints[c] for c in cols)
    return Recording(rec.t, names, rec.cmd_q[:, cols], rec.cmd_qd[:, cols], rec.q[:, cols], rec.qd[:, cols],
                     tuple(d for d in rec.driven if d in names), rec.meta)


# ------------------------------------------------------------------------------ the node graph's MCAP
# Measured states come from ``joint_states`` (sensor_msgs/JointState, one per motor tick) and commands from
# ``joint_goals`` (slider_msgs/JointCommand); both carry joint names, so the columns are matched by name. Each
# state sample is paired with the latest goal stamped at or before it (sample and hold, as the controller
# applies goals). Times are the messages' header stamps; dropped messages show up in ``validate`` as missing
# samples, not as a silently shifted fit.

STATES_TOPIC = "joint_states"
GOALS_TOPIC = "joint_goals"


def _stamp(msg: Any, log_time_ns: int) -> int:
    """Header stamp (ns, integer: epoch seconds as float64 would lose the sub-microsecond part), else log time."""
    st = msg.header.stamp
    ns = int(st.sec) * 1_000_000_000 + int(st.nanosec)
    return ns if ns > 0 else log_time_ns


def load_mcap(path: str | Path, states_topic: str = STATES_TOPIC, goals_topic: str = GOALS_TOPIC,
              driven: tuple[str, ...] = ()) -> Recording:
    """A Recording from an MCAP file; RecordingError if a topic is missing or names disagree."""
    from slider_stack.graph import messages as M  # cyclonedds' IDL types: only for an MCAP
    from slider_stack.graph.mcap import read_recording

    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"recording {p} does not exist")
    states: list[tuple[int, Any]] = []
    goals: list[tuple[int, Any]] = []
    for rm in read_recording(p):
        topic = rm.topic.strip("/")  # the recorder writes ROS names, "/joint_states"
        if topic == states_topic.strip("/"):
            msg = M.JointState.deserialize(rm.data)
            states.append((_stamp(msg, rm.log_time_ns), msg))
        elif topic == goals_topic.strip("/"):
            msg = M.JointCommand.deserialize(rm.data)
            goals.append((_stamp(msg, rm.log_time_ns), msg))
    if not states:
        raise RecordingError(f"{p}: no {states_topic!r} messages (was the recorder subscribed to it?)")
    if not goals:
        raise RecordingError(f"{p}: no {goals_topic!r} messages: the commands are needed to replay the motion")
    states.sort(key=lambda s: s[0])
    goals.sort(key=lambda g: g[0])
    names = tuple(states[0][1].name)
    for ns, msg in states:
        if tuple(msg.name) != names:
            raise RecordingError(f"{p}: joint_states at t={(ns - states[0][0]) * 1e-9:.3f} s names "
                                 f"{tuple(msg.name)}, the first had {names}")
    origin = states[0][0]
    goal_t = np.array([g[0] - origin for g in goals], dtype=np.int64)
    n, j = len(states), len(names)
    t_ns = np.array([s[0] - origin for s in states], dtype=np.int64)
    t = t_ns * 1e-9
    q = np.array([s[1].position for s in states], float).reshape(n, j)
    if all(len(s[1].velocity) == j for s in states):
        qd = np.array([s[1].velocity for s in states], float).reshape(n, j)
    else:  # a source that sends no velocities: differentiate the positions (only qd[0] enters the fit)
        qd = np.gradient(q, t, axis=0) if n > 1 else np.zeros((n, j))
    first = int(np.searchsorted(goal_t, t_ns[0], side="right")) - 1
    start = int(np.flatnonzero(t_ns >= goal_t[0])[0]) if first < 0 else 0  # drop states before the first goal
    cmd_q = np.full((n, j), np.nan)
    cmd_qd = np.zeros((n, j))
    for k in range(start, n):
        g = goals[int(np.searchsorted(goal_t, t_ns[k], side="right")) - 1][1]
        col = {name: i for i, name in enumerate(g.name)}
        missing = [name for name in names if name not in col]
        if missing:
            raise RecordingError(f"{p}: joint_goals at t={t[k]:.3f} s lack joint(s) {missing}")
        idx = [col[name] for name in names]
        cmd_q[k] = np.asarray(g.position, float)[idx]
        if len(g.velocity):
            cmd_qd[k] = np.asarray(g.velocity, float)[idx]
    sl = slice(start, n)
    return Recording(t=t[sl] - t[start], joints=names, cmd_q=cmd_q[sl], cmd_qd=cmd_qd[sl], q=q[sl], qd=qd[sl],
                     driven=driven, meta={"source": f"mcap:{p.name}"})
