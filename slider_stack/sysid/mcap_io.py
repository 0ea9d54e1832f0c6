"""Read a sysid recording from the node graph's MCAP recorder (``nodes/recorder.py``).

Measured states come from ``joint_states`` (sensor_msgs/JointState, one per motor tick) and commands from
``joint_goals`` (slider_msgs/JointCommand); both carry joint names, so the columns are matched by name. Each
state sample is paired with the latest goal stamped at or before it (sample and hold, as the controller
applies goals). Times are the messages' header stamps. The result goes through ``recording.validate`` when
fitted, so dropped messages show up as missing samples, not as a silently shifted fit.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from slider_stack.sysid.recording import Recording, RecordingError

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
    from slider_stack.graph import messages as M
    from slider_stack.nodes.recorder import read_recording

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
