"""The node graph: separate processes over Cyclone DDS with ROS 2's names, types, CDR and QoS (report 2.1).

- `messages`: ROS 2 message types (std_msgs, geometry_msgs, sensor_msgs, nav_msgs, tf2_msgs) and `slider_msgs`
  as Cyclone IdlStructs named `<pkg>::msg::dds_::<Name>_`; `rosidl` derives their `.msg` text and schemas.
- `cdr`: fixed-layout codecs for the hot path (byte-identical to the reference serializer).
- `transport`: `Context` (one participant, one WaitSet), publishers and subscriptions on `rt/<topic>`, QoS
  profiles; discovery from ROS 2's variables (LOCALHOST by default: every socket on 127.0.0.1, `sockets`).
- `rosgraph`: `ros_discovery_info`, so ROS 2 tools list our nodes with their publishers and subscriptions.
- `node`: the node base (lifecycle, parameters, declared ports, rate timers with jitter/miss statistics, signals).
- `launch`: graph files and the `Launcher` (Python API of `slider launch`); `graphs/`: robot and policy_check
  (the twin's graph lives with `slider walk` in `slider_stack/twin/graphs/`).
- `topics`: the stack's topic names and types. `testing`: helpers for tests of nodes and graphs.

    from slider_stack.graph.launch import Launcher, load_graph
    with Launcher(load_graph("policy_check").override("policy", policy="policies/walk.onnx")) as g:
        g.wait(timeout_s=20)
    print(g.result.nodes["policy"].stats["steps"])
"""
