"""Reading the recorder node's MCAP: states and goals matched by name and time; dropped messages are caught."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slider_stack.graph import messages as M
from slider_stack.robot import description as D
from slider_stack.sysid.recording import Recording, RecordingError, load, validate


def _write(path: Path, rec: Recording, drop: tuple[int, ...] = (), goals: bool = True) -> Path:
    """An MCAP as nodes/recorder.py writes it: ros2msg schemas, cdr messages, '/<topic>' channels."""
    from mcap.writer import Writer

    from slider_stack.graph.rosidl import ros_type, schema_text

    with path.open("wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        ch = {}
        for topic, cls in (("joint_states", M.JointState), ("joint_goals", M.JointCommand)):
            sid = w.register_schema(ros_type(cls), "ros2msg", schema_text(cls).encode())
            ch[topic] = w.register_channel("/" + topic, "cdr", sid)
        t0 = 1_700_000_000 * 10**9
        for k in range(rec.n):
            ns = t0 + int(round(rec.t[k] * 1e9))
            stamp = M.Header(stamp=M.Time(sec=ns // 10**9, nanosec=ns % 10**9))
            if k not in drop:
                st = M.JointState(header=stamp, name=list(rec.joints), position=list(rec.q[k]),
                                  velocity=list(rec.qd[k]), effort=[])
                w.add_message(ch["joint_states"], log_time=ns, data=st.serialize(), publish_time=ns)
            if goals:  # the goal of tick k is sent just after its state (reversed joint order: matched by name)
                g = M.JointCommand(header=M.Header(stamp=M.Time(sec=(ns + 1000) // 10**9, nanosec=(ns + 1000) % 10**9)),
                                   name=list(reversed(rec.joints)), position=list(rec.cmd_q[k][::-1]),
                                   velocity=list(rec.cmd_qd[k][::-1]))
                w.add_message(ch["joint_goals"], log_time=ns + 1000, data=g.serialize(), publish_time=ns + 1000)
        w.finish()
    return path


def test_mcap_round_trip(hip_recording: Recording, desc: D.RobotDescription, tmp_path: Path) -> None:
    back = load(_write(tmp_path / "r.mcap", hip_recording))
    validate(back, desc)
    assert back.joints == hip_recording.joints
    # the state of tick k pairs with the goal in force at its stamp: the one sent at tick k-1
    np.testing.assert_allclose(back.q, hip_recording.q[1:])
    np.testing.assert_allclose(back.cmd_q, hip_recording.cmd_q[:-1])
    np.testing.assert_allclose(back.t, hip_recording.t[1:] - hip_recording.t[1], atol=1e-8)


def test_mcap_dropped_states_are_missing_samples(hip_recording: Recording, desc: D.RobotDescription,
                                                 tmp_path: Path) -> None:
    back = load(_write(tmp_path / "r.mcap", hip_recording, drop=(50, 51)))
    with pytest.raises(RecordingError, match="missing samples"):
        validate(back, desc)


def test_mcap_without_goals(hip_recording: Recording, tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="no 'joint_goals' messages"):
        load(_write(tmp_path / "r.mcap", hip_recording, goals=False))


def test_export_command(hip_recording: Recording, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from slider_stack.cli import main

    mcap = _write(tmp_path / "r.mcap", hip_recording)
    assert main(["sysid", "export", str(mcap), "--out", str(tmp_path / "r.parquet")]) == 0
    assert load(tmp_path / "r.parquet").n == hip_recording.n - 1
    broken = _write(tmp_path / "b.mcap", hip_recording, drop=(7,))
    assert main(["sysid", "export", str(broken), "--out", str(tmp_path / "b.parquet")]) == 2
    assert "missing samples" in capsys.readouterr().err
