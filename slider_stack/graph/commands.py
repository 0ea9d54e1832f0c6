"""`slider launch GRAPH` (run a node graph as processes) and `slider graph GRAPH` (show its wiring, --dot)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

import yaml

from slider_stack.graph.launch import GraphSpec, Launcher, load_graph, shipped_graphs


def _apply_sets(spec: GraphSpec, sets: list[str]) -> GraphSpec:
    for item in sets or []:
        key, sep, value = item.partition("=")
        node, dot, param = key.partition(".")
        if not sep or not dot or not param:
            raise ValueError(f"--set wants NODE.PARAM=VALUE, got {item!r}")
        spec = spec.override(node, **{param: yaml.safe_load(value)})
    return spec


def wiring(spec: GraphSpec) -> list[tuple[str, str, str, str]]:
    """(node, "in"/"out", topic, ROS type) for every declared port of every node."""
    from slider_stack.graph import params as P
    from slider_stack.graph.rosidl import ros_type
    from slider_stack.graph.run import node_class

    rows = []
    for n in spec.nodes:
        cls = node_class(n.kind)
        p = P.parse(cls.Params, n.params, f"node {n.name}")
        for direction, ports in (("in", cls.inputs(p)), ("out", cls.outputs(p))):
            for port in ports.values():
                rows.append((n.name, direction, port.topic, ros_type(port.msg_type)))
    return rows


def dot(spec: GraphSpec) -> str:
    """The graph as Graphviz DOT: nodes as boxes, topics as ellipses, labelled with their ROS types."""
    rows = wiring(spec)
    out = [f'digraph "{spec.name}" {{', "  rankdir=LR;", "  node [fontname=Helvetica];"]
    for n in spec.nodes:
        out.append(f'  "{n.name}" [shape=box, style=filled, fillcolor="#dde8f8", label="{n.name}\\n({n.kind})"];')
    topics = {}
    for _, _, topic, typ in rows:
        topics[topic] = typ
    for topic, typ in topics.items():
        out.append(f'  "/{topic}" [shape=ellipse, label="/{topic}\\n{typ}"];')
    for node, direction, topic, _ in rows:
        out.append(f'  "{node}" -> "/{topic}";' if direction == "out" else f'  "/{topic}" -> "{node}";')
    out.append("}")
    return "\n".join(out) + "\n"


def _graph(args: argparse.Namespace) -> int:
    spec = _apply_sets(load_graph(args.graph), args.set)
    if args.dot:
        sys.stdout.write(dot(spec))
        return 0
    print(f"graph {spec.name}: {spec.description}".rstrip(": "))
    for n in spec.nodes:
        print(f"  {n.name:<18} {n.kind:<18} stop_order {n.stop_order:>3}  {'required' if n.required else ''}")
    for node, direction, topic, typ in wiring(spec):
        print(f"    {node:<16} {'->' if direction == 'out' else '<-'} /{topic:<28} {typ}")
    return 0


def _launch(args: argparse.Namespace) -> int:
    spec = _apply_sets(load_graph(args.graph), args.set)
    if getattr(args, "robot", None):
        from dataclasses import replace
        from pathlib import Path

        spec = replace(spec, robot=str(Path(args.robot).resolve()))
    launcher = Launcher(spec, run_dir=args.run_dir, domain_id=args.domain_id, quiet=False, monitor=True)
    launcher.start()
    print(launcher.status_table(), flush=True)
    reason = "interrupted"
    try:
        reason = launcher.wait(args.duration, status_every_s=args.status_every or None)
    finally:
        result = launcher.stop(reason)
    print(f"graph {spec.name} stopped ({result.reason}); stop order: {', '.join(result.stop_sequence)}")
    for r in result.nodes.values():
        timers = r.stats.get("timers", []) if r.stats else []
        t = timers[0] if timers else {}
        extra = (f"  {t['rate_hz']:.0f} Hz, {t['ticks']} ticks, {t['deadline_misses']} misses, "
                 f"jitter p99 {t['jitter_p99_us']:.0f} us") if t else ""
        print(f"  {r.name:<18} exit {r.exit_code}{extra}   log {r.log}")
    if reason in ("timeout", "interrupted"):
        return 0 if result.ok or reason == "interrupted" else 1
    return 1


def register(sub: Any) -> None:
    """Add `slider launch` and `slider graph`."""
    graphs = ", ".join(shipped_graphs())
    p = sub.add_parser("launch", help="run a node graph (each node a process; motors stop first)",
                       description="Start every node of GRAPH as its own process over Cyclone DDS (ROS 2 topics "
                       "and types), print their status, and stop the whole graph, motor controller first, when "
                       "any required node exits, at --duration, or on Ctrl-C. Each node's log and stats go to "
                       f"the run folder. Shipped graphs: {graphs}.")
    p.add_argument("graph", help="graph YAML file, or the name of a shipped graph")
    p.add_argument("--duration", type=float, help="stop after this many seconds (default: run until Ctrl-C)")
    p.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE", help="override a node parameter")
    p.add_argument("--domain-id", type=int, help="DDS domain (default: the graph's, else ROS_DOMAIN_ID or 0)")
    p.add_argument("--run-dir", help="folder for node logs and stats (default runs/launch/<graph>-<time>)")
    p.add_argument("--status-every", type=float, default=5.0, help="print the status table every S s (0: never)")
    p.set_defaults(func=_launch)

    g = sub.add_parser("graph", help="show a node graph's nodes and topics (or --dot for Graphviz)",
                       description="List the nodes of GRAPH and the topics each publishes and subscribes, with "
                       f"their ROS 2 types; --dot prints Graphviz DOT (`| dot -Tsvg`). Shipped graphs: {graphs}.")
    g.add_argument("graph", help="graph YAML file, or the name of a shipped graph")
    g.add_argument("--dot", action="store_true", help="print Graphviz DOT")
    g.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE", help="override a node parameter")
    g.set_defaults(func=_graph)
