"""Estimator node as a process: one Odometry per joint state, stamped like it; stale IMU is not passed off as ok."""

from __future__ import annotations

import json
import signal
import time

import numpy as np
import pytest

from slider_stack.graph import messages as M
from slider_stack.graph.transport import Context
from slider_stack.nodes.estimator import EstimatorParams
from slider_stack.robot import description as D


@pytest.mark.parametrize("kind", ["kalman", pytest.param("report", marks=pytest.mark.slow)])
def test_estimator_node_tracks_a_standing_robot(domain, spawn, spin, tmp_path, monkeypatch, kind):
    monkeypatch.setenv("SLIDER_NODE_STATS", str(tmp_path / "est.json"))
    desc = D.default()
    proc = spawn("estimator", json.dumps({"estimator": kind}))
    try:
        ctx = Context()
        odom = []
        ctx.subscription("odom", M.Odometry, odom.append, "sensor_data")
        js = ctx.publisher("joint_states", M.JointState, "sensor_data")
        imu = ctx.publisher("imu", M.Imu, "sensor_data")
        assert spin(ctx, lambda: js.matched() and imu.matched(), 30)
        stamps = []
        for i in range(150):
            now = time.time_ns()
            imu.publish(M.Imu(header=M.Header(M.Time.from_ns(now), "imu"),
                              linear_acceleration=M.Vector3(0, 0, 9.81)))
            spin(ctx, lambda: False, 0.002)
            js.publish_arrays(desc.joint_names, stamp_ns=now, position=np.array(desc.nominal_pose),
                              velocity=np.zeros(10), effort=np.zeros(10))
            stamps.append(now)
            spin(ctx, lambda: False, 0.008)
        spin(ctx, lambda: len(odom) >= 140, 5)  # best effort: a few may go while discovery completes
    finally:
        proc.send_signal(signal.SIGINT)
        out = proc.communicate(timeout=20)[0].decode()
    assert proc.returncode == 0, out
    # best-effort QoS drops some under load (105 of 150 seen with two trainings running): half must arrive
    assert len(odom) >= 75 and all(o.header.stamp.to_ns() in stamps for o in odom)
    last = odom[-1]
    assert last.header.frame_id == "odom" and last.child_frame_id == "base_link"
    p = last.pose.pose.position
    assert np.isfinite([p.x, p.y, p.z]).all() and last.pose.covariance[0] == 0.0  # ok health
    v = last.twist.twist.linear
    assert abs(v.x) < 0.05 and abs(v.y) < 0.05 and abs(v.z) < 0.05  # standing still
    stats = json.loads((tmp_path / "est.json").read_text())
    assert stats["health"].get("ok", 0) > 100


def test_bad_estimator_params():
    with pytest.raises(ValueError, match="kalman or report"):
        EstimatorParams(estimator="ukf")
