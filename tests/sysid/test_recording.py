"""Recording format: parquet round trip, and clear errors for missing samples, wrong names, broken files."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from slider_stack.robot import description as D
from slider_stack.sysid.recording import Recording, RecordingError, load, load_parquet, save_parquet, select, validate


def test_parquet_round_trip(hip_recording: Recording, tmp_path: Path) -> None:
    p = save_parquet(hip_recording, tmp_path / "r.parquet")
    back = load(p)
    assert back.joints == hip_recording.joints and back.driven == ("right_hip_pitch",)
    for name in ("t", "cmd_q", "cmd_qd", "q", "qd"):
        np.testing.assert_array_equal(getattr(back, name), getattr(hip_recording, name))
    assert back.meta["source"] == "sim"


def test_valid_recording_passes(hip_recording: Recording, desc: D.RobotDescription) -> None:
    assert validate(hip_recording, desc) is hip_recording
    assert hip_recording.dt == pytest.approx(0.01)


def test_nan_is_missing_samples(hip_recording: Recording, desc: D.RobotDescription) -> None:
    q = hip_recording.q.copy()
    q[40:43, 1] = np.nan
    with pytest.raises(RecordingError, match=r"missing samples.*3 non-finite.*right_hip_pitch"):
        validate(replace(hip_recording, q=q), desc)


def test_dropped_ticks_are_missing_samples(hip_recording: Recording, desc: D.RobotDescription) -> None:
    keep = np.r_[0:100, 105:hip_recording.n]  # 5 ticks lost, e.g. a stalled bus
    rec = Recording(hip_recording.t[keep], hip_recording.joints, *(getattr(hip_recording, n)[keep]
                    for n in ("cmd_q", "cmd_qd", "q", "qd")), hip_recording.driven)
    with pytest.raises(RecordingError, match=r"missing samples: 1 irregular interval.*60\.0 ms, expected 10\.0"):
        validate(rec, desc)


def test_time_going_backwards(hip_recording: Recording, desc: D.RobotDescription) -> None:
    t = hip_recording.t.copy()
    t[50] = t[48]
    with pytest.raises(RecordingError, match="not strictly increasing"):
        validate(replace(hip_recording, t=t), desc)


def test_wrong_joint_name(hip_recording: Recording, desc: D.RobotDescription) -> None:
    joints = list(hip_recording.joints)
    joints[1] = "right_hip_pich"
    with pytest.raises(RecordingError, match=r"unknown joint\(s\) \['right_hip_pich'\]"):
        validate(replace(hip_recording, joints=tuple(joints), driven=()), desc)


def test_joint_order_and_shapes(hip_recording: Recording, desc: D.RobotDescription) -> None:
    rev = tuple(reversed(hip_recording.joints))
    with pytest.raises(RecordingError, match="description's order"):
        validate(replace(hip_recording, joints=rev), desc)
    with pytest.raises(RecordingError, match=r"q has shape \(\d+, 9\)"):
        validate(replace(hip_recording, q=hip_recording.q[:, 1:]), desc)


def test_select_keeps_order(hip_recording: Recording) -> None:
    sub = select(hip_recording, ["right_slide", "right_hip_pitch"])
    assert sub.joints == ("right_hip_pitch", "right_slide") and sub.q.shape == (hip_recording.n, 2)
    np.testing.assert_array_equal(sub.q[:, 0], hip_recording.q[:, 1])


def test_broken_and_incomplete_files(hip_recording: Recording, tmp_path: Path) -> None:
    bad = tmp_path / "bad.parquet"
    bad.write_bytes(b"PAR1 this is not parquet")
    with pytest.raises(RecordingError, match="not a readable parquet"):
        load_parquet(bad)
    with pytest.raises(FileNotFoundError):
        load_parquet(tmp_path / "none.parquet")
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"t": np.arange(20.0), "q.right_hip_pitch": np.zeros(20)}), tmp_path / "inc.parquet")
    with pytest.raises(RecordingError, match=r"missing column\(s\) \['cmd_q.right_hip_pitch'\]"):
        load_parquet(tmp_path / "inc.parquet")
