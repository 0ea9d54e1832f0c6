"""A real ROS 2 node (rclpy, run in the ROS 2 venv, not the stack's): what a ROS 2 user sees of a running graph.

    python ros2_probe.py OUT.json --nodes sim,policy,imu --messages 20 --cmd-vx 0.2 --timeout 20

Waits until every listed node is in `get_node_names_and_namespaces()`, records each node's publishers and
subscriptions, takes `--messages` samples of /joint_states, /imu and /odom with ROS 2's default (reliable)
subscription QoS, publishes TwistStamped on /cmd_vel, and writes everything to OUT.json. Exit 0 when all of it
arrived, 1 on a timeout (OUT.json still says what did).
"""

import argparse
import json
import sys
import time

import rclpy
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState


def _stamp(h):
    return [h.stamp.sec, h.stamp.nanosec]


def _v3(v):
    return [v.x, v.y, v.z]


def _q(q):
    return [q.x, q.y, q.z, q.w]


def joint_state(m):
    return {"stamp": _stamp(m.header), "name": list(m.name), "position": list(m.position),
            "velocity": list(m.velocity), "effort": list(m.effort)}


def imu(m):
    return {"stamp": _stamp(m.header), "frame_id": m.header.frame_id, "orientation": _q(m.orientation),
            "angular_velocity": _v3(m.angular_velocity), "linear_acceleration": _v3(m.linear_acceleration)}


def odometry(m):
    return {"stamp": _stamp(m.header), "frame_id": m.header.frame_id, "child_frame_id": m.child_frame_id,
            "position": _v3(m.pose.pose.position), "orientation": _q(m.pose.pose.orientation),
            "linear": _v3(m.twist.twist.linear), "angular": _v3(m.twist.twist.angular)}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--nodes", required=True)
    ap.add_argument("--messages", type=int, default=20)
    ap.add_argument("--cmd-vx", type=float, default=0.2)
    ap.add_argument("--timeout", type=float, default=20.0)
    a = ap.parse_args()
    want = set(a.nodes.split(","))
    rclpy.init()
    node = Node("ros2_probe")
    got = {"joint_states": [], "imu": [], "odom": []}
    for topic, typ, conv in (("joint_states", JointState, joint_state), ("imu", Imu, imu),
                             ("odom", Odometry, odometry)):
        node.create_subscription(typ, "/" + topic, lambda m, t=topic, c=conv: got[t].append(c(m)), 10)
    cmd = node.create_publisher(TwistStamped, "/cmd_vel", 10)
    out = {"nodes": [], "endpoints": {}, "messages": got, "cmd_sent": 0, "t_nodes_s": None}
    t0 = time.monotonic()
    end = t0 + a.timeout
    ok = False
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
        names = {n for n, _ in node.get_node_names_and_namespaces()}
        if out["t_nodes_s"] is None and want <= names:
            out["t_nodes_s"] = time.monotonic() - t0
        if out["t_nodes_s"] is not None:
            msg = TwistStamped()
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.twist.linear.x = a.cmd_vx
            cmd.publish(msg)
            out["cmd_sent"] += 1
        if out["t_nodes_s"] is not None and out["cmd_sent"] >= 40 and all(len(v) >= a.messages for v in got.values()):
            ok = True
            break
    # each node's endpoints as `ros2 node info` shows them once the run is under way (a node announces itself
    # before it has made its publishers and subscriptions)
    out["nodes"] = sorted(node.get_node_names_and_namespaces())
    for n, ns in out["nodes"]:
        out["endpoints"][n] = {
            "publishers": sorted(t for t, _ in node.get_publisher_names_and_types_by_node(n, ns)),
            "subscriptions": sorted(t for t, _ in node.get_subscriber_names_and_types_by_node(n, ns))}
    with open(a.out, "w") as f:
        json.dump(out, f)
    node.destroy_node()
    rclpy.shutdown()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
