"""Graph files and the launcher: every node its own process; any death or Ctrl-C stops the graph, motors first.

A graph file (YAML) lists the nodes with their kind, parameters and, optionally, `stop_order` and `required`:

    name: policy_check
    robot: null               # robot description TOML (relative to this file), default the shipped SLIDER
    domain_id: null           # default ROS_DOMAIN_ID (0)
    nodes:
      - {name: sim, kind: sim_plant, params: {rate_hz: 500}}
      - {name: policy, kind: policy, params_file: policy.yaml, params: {action_scale: 0.75}}

Python API (used by `slider launch` and `slider walk`):

    spec = load_graph("twin.yaml").override("policy", action_scale=0.5)
    with Launcher(spec) as graph:           # starts every node
        reason = graph.wait(timeout_s=30)   # a node died, timeout, or Ctrl-C
    graph.result                            # GraphResult: per-node exit code, stats, log file
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import subprocess
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from slider_stack import config as C
from slider_stack.graph import messages as M
from slider_stack.graph import registry
from slider_stack.graph.node import STATUS_TOPIC, State
from slider_stack.graph.registry import DEFAULT_STOP_ORDER
from slider_stack.graph.run import command as node_command
from slider_stack.graph.shipped import GRAPH_DIRS, shipped_graphs
from slider_stack.graph.transport import Context, apply_default_config, discovery_from_env

NODE_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class NodeSpec:
    """One node of a graph: name, kind, parameters, stop order (lower stops first), required."""

    name: str
    kind: str
    params: Mapping[str, Any] = field(default_factory=dict)
    stop_order: int = DEFAULT_STOP_ORDER
    required: bool = True
    start_delay_s: float = 0.0
    realtime_priority: int | None = None  # SCHED_FIFO 1..99 for the whole node process (root or CAP_SYS_NICE)
    cpus: tuple[int, ...] | None = None  # CPU affinity of the whole node process (None: any CPU)


@dataclass(frozen=True)
class GraphSpec:
    """A graph: its nodes, robot description and DDS domain."""

    name: str
    nodes: tuple[NodeSpec, ...]
    robot: str | None = None
    domain_id: int | None = None
    description: str = ""

    def node(self, name: str) -> NodeSpec:
        """The node called `name`."""
        for n in self.nodes:
            if n.name == name:
                return n
        raise ValueError(f"graph {self.name!r} has no node {name!r}; nodes: {[n.name for n in self.nodes]}")

    def override(self, node: str, **params: Any) -> GraphSpec:
        """A copy with some of one node's parameters replaced."""
        target = self.node(node)
        new = replace(target, params={**target.params, **params})
        return replace(self, nodes=tuple(new if n.name == node else n for n in self.nodes))

    def without(self, *names: str) -> GraphSpec:
        """A copy without the named nodes."""
        for n in names:
            self.node(n)
        return replace(self, nodes=tuple(n for n in self.nodes if n.name not in names))


@dataclass(frozen=True)
class _NodeEntry:
    """A node as a graph file writes it (see the module docstring)."""

    kind: str
    name: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    params_file: str | None = None
    stop_order: int | None = None
    required: bool = True
    start_delay_s: float = field(default=0.0, metadata=C.bounds(ge=0))
    realtime_priority: int | None = field(default=None, metadata=C.bounds(ge=1, le=99))
    cpus: tuple[int, ...] | None = field(default=None, metadata=C.bounds(ge=0))

    def __post_init__(self) -> None:
        if self.cpus is not None and not self.cpus:
            raise ValueError("cpus: a non-empty list of CPU numbers (or absent)")


@dataclass(frozen=True)
class _GraphFile:
    nodes: tuple[_NodeEntry, ...]
    name: str | None = None
    description: str = ""
    robot: str | None = None  # relative to the graph file
    domain_id: int | None = field(default=None, metadata=C.bounds(ge=0, le=232))

    def __post_init__(self) -> None:
        if not self.nodes:
            raise ValueError("nodes: must be a non-empty list")


def graph_from_dict(raw: Mapping[str, Any], base_dir: Path = Path("."), source: str = "<graph>") -> GraphSpec:
    """A GraphSpec from a parsed graph file by the one config loader; unknown keys, duplicate names and bad values
    raise ConfigError (a ValueError) naming the file and key."""
    g = C.parse(_GraphFile, raw, source)
    nodes = []
    for i, n in enumerate(g.nodes):
        name = n.name or n.kind
        params: dict[str, Any] = {}
        if n.params_file:
            params.update(C.read(base_dir / n.params_file))
        params.update(n.params)
        stop = n.stop_order if n.stop_order is not None else registry.stop_order(n.kind)
        nodes.append(NodeSpec(name=name, kind=n.kind, params=params, stop_order=stop, required=n.required,
                              start_delay_s=n.start_delay_s, realtime_priority=n.realtime_priority, cpus=n.cpus))
    names = [n.name for n in nodes]
    dup = sorted({x for x in names if names.count(x) > 1})
    if dup:
        raise C.ConfigError(source, "nodes", f"duplicate node name(s) {dup}")
    robot = str((base_dir / g.robot).resolve()) if g.robot else None
    return GraphSpec(name=g.name or Path(source).stem, nodes=tuple(nodes), robot=robot, domain_id=g.domain_id,
                     description=g.description)


def load_graph(path: str | Path) -> GraphSpec:
    """A GraphSpec from a YAML file; a bare name ("robot", "twin", "policy_check") means a shipped graph."""
    p = Path(path)
    if not p.exists():
        p = next((d / f"{p.name}.yaml" for d in GRAPH_DIRS if (d / f"{p.name}.yaml").exists()), p)
    if not p.exists():
        raise FileNotFoundError(f"no graph file {path} (shipped graphs: {shipped_graphs()})")
    return graph_from_dict(C.read(p, by_name=("nodes",)), p.parent, str(p))


# ---------------------------------------------------------------- processes
@dataclass
class NodeProcess:
    """A running (or finished) node process."""

    spec: NodeSpec
    popen: subprocess.Popen
    log_path: Path
    stats_path: Path
    started: float
    exit_code: int | None = None

    def poll(self) -> int | None:
        """Exit code if it has exited."""
        if self.exit_code is None:
            self.exit_code = self.popen.poll()
        return self.exit_code

    def stats(self) -> dict[str, Any]:
        """The node's own stats file (written on exit), or {} if it died without writing one."""
        try:
            return json.loads(self.stats_path.read_text())
        except (OSError, ValueError):
            return {}


@dataclass(frozen=True)
class NodeResult:
    """How one node ended: exit code (negative: killed by that signal), its stats, its log file."""

    name: str
    kind: str
    exit_code: int | None
    stats: Mapping[str, Any]
    log: str


@dataclass(frozen=True)
class GraphResult:
    """How the graph ended: the reason, the order nodes were stopped in, and each node's result."""

    reason: str
    stop_sequence: tuple[str, ...]
    nodes: Mapping[str, NodeResult]

    @property
    def ok(self) -> bool:
        """Every node exited 0."""
        return all(r.exit_code == 0 for r in self.nodes.values())


def _die_with_parent() -> None:
    """preexec: SIGTERM this child when the launcher dies (Linux), so no node outlives a killed launcher."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class Launcher:
    """Starts a graph's nodes as processes, watches them, and stops them in stop order."""

    def __init__(self, spec: GraphSpec, run_dir: str | Path | None = None, domain_id: int | None = None,
                 stop_timeout_s: float = 3.0, env: Mapping[str, str] | None = None, quiet: bool = True,
                 monitor: bool = False) -> None:
        self.spec = spec
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.run_dir = Path(run_dir) if run_dir else Path("runs") / "launch" / f"{spec.name}-{stamp}-{os.getpid()}"
        self.domain_id = domain_id if domain_id is not None else spec.domain_id
        self.stop_timeout_s = stop_timeout_s
        self.extra_env = dict(env or {})
        self.quiet = quiet
        self.monitor = monitor  # subscribe to the nodes' NodeStatus (lifecycle, rate, misses) for status_table
        self.node_status: dict[str, Any] = {}
        self._ctx: Any = None
        self.procs: dict[str, NodeProcess] = {}
        self.on_spawn: Any = None  # called with each node's pid right after it starts (e.g. into a cgroup)
        self.result: GraphResult | None = None
        self._stop_sequence: list[str] = []

    # -------------------------------------------------------------- start
    def _env(self) -> dict[str, str]:
        env = dict(os.environ)
        env.update(self.extra_env)
        apply_default_config(env)
        if discovery_from_env(env).range == "OFF" and len(self.spec.nodes) > 1 and not env.get("CYCLONEDDS_URI"):
            raise ValueError("ROS_AUTOMATIC_DISCOVERY_RANGE=OFF: the graph's node processes could not discover each "
                             "other; use LOCALHOST (the default) to keep the graph on this machine")
        if self.domain_id is not None:
            env["ROS_DOMAIN_ID"] = str(self.domain_id)
        env.setdefault("PYTHONUNBUFFERED", "1")
        for var in NODE_THREAD_VARS:  # one process per node: no BLAS/OpenMP thread pools fighting the loops
            env.setdefault(var, "1")
        return env

    def start(self) -> Launcher:
        """Start every node (in file order, honouring start_delay_s)."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        env = self._env()
        if self.monitor:
            self._start_monitor(env)
        t0 = time.monotonic()
        for spec in sorted(self.spec.nodes, key=lambda n: n.start_delay_s):
            while time.monotonic() - t0 < spec.start_delay_s:
                time.sleep(0.01)
            cmd = node_command(spec.kind, "--name", spec.name, "--params", json.dumps(dict(spec.params)))
            if self.spec.robot:
                cmd += ["--robot", self.spec.robot]
            if spec.realtime_priority is not None:
                cmd += ["--realtime-priority", str(spec.realtime_priority)]
            if spec.cpus is not None:
                cmd += ["--cpus", ",".join(str(c) for c in spec.cpus)]
            log = self.run_dir / f"{spec.name}.log"
            stats = self.run_dir / f"{spec.name}.stats.json"
            stats.unlink(missing_ok=True)
            with open(log, "wb") as fh:
                popen = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
                                         if spec.kind != "joystick" else None,
                                         env={**env, "SLIDER_NODE_STATS": str(stats)},
                                         start_new_session=True, preexec_fn=_die_with_parent)
            self.procs[spec.name] = NodeProcess(spec, popen, log, stats, time.monotonic())
            if self.on_spawn is not None:
                self.on_spawn(popen.pid)
            self._say(f"started {spec.name} ({spec.kind}) pid {popen.pid}")
        return self

    def _start_monitor(self, env: Mapping[str, str]) -> None:
        self._ctx = Context(int(env.get("ROS_DOMAIN_ID", "0")), env=env)
        self._ctx.subscription(STATUS_TOPIC, M.NodeStatus, lambda m: self.node_status.__setitem__(m.node, m))

    def _say(self, text: str) -> None:
        if not self.quiet:
            print(f"[launch {self.spec.name}] {text}", flush=True)

    # -------------------------------------------------------------- watch
    def exited(self) -> list[NodeProcess]:
        """Nodes that have exited."""
        return [p for p in self.procs.values() if p.poll() is not None]

    def wait(self, timeout_s: float | None = None, poll_s: float = 0.02, status_every_s: float | None = None) -> str:
        """Block until a required node exits (its name in the reason), the timeout, or Ctrl-C ("interrupted")."""
        end = None if timeout_s is None else time.monotonic() + timeout_s
        next_status = time.monotonic() + (status_every_s or 0)
        try:
            while True:
                for p in self.procs.values():
                    if p.poll() is not None and p.spec.required:
                        return f"node {p.spec.name} exited with {p.exit_code}"
                if end is not None and time.monotonic() >= end:
                    return "timeout"
                if status_every_s and time.monotonic() >= next_status:
                    print(self.status_table(), flush=True)
                    next_status = time.monotonic() + status_every_s
                if self._ctx is not None:
                    self._ctx.spin_once(poll_s)
                else:
                    time.sleep(poll_s)
        except KeyboardInterrupt:
            return "interrupted"

    def status_table(self) -> str:
        """One line per node: pid, alive/exit code, uptime; with `monitor`, lifecycle state, rate, misses, jitter."""

        lines = [f"{'node':<18}{'kind':<18}{'pid':>8}  {'status':<16}{'state':<12}{'rate Hz':>8}{'misses':>8}"
                 f"{'jit p99 us':>11}"]
        for p in self.procs.values():
            rc = p.poll()
            status = f"up {time.monotonic() - p.started:6.1f} s" if rc is None else f"exited {rc}"
            st = self.node_status.get(p.spec.name)
            extra = (f"{State(st.state).name:<12}{st.rate_hz:>8.0f}{st.deadline_misses:>8}{st.jitter_p99_us:>11.0f}"
                     if st is not None and st.state in {s.value for s in State} else "")
            lines.append(f"{p.spec.name:<18}{p.spec.kind:<18}{p.popen.pid:>8}  {status:<16}{extra}")
        return "\n".join(lines)

    # -------------------------------------------------------------- stop
    def _stop_group(self, group: Sequence[NodeProcess]) -> None:
        live = [p for p in group if p.poll() is None]
        for p in live:
            self._stop_sequence.append(p.spec.name)
            try:
                p.popen.send_signal(signal.SIGINT)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + self.stop_timeout_s
        for sig in (signal.SIGTERM, signal.SIGKILL):
            while time.monotonic() < deadline and any(p.poll() is None for p in live):
                time.sleep(0.01)
            stragglers = [p for p in live if p.poll() is None]
            if not stragglers:
                break
            for p in stragglers:
                self._say(f"{p.spec.name} did not stop: {signal.Signals(sig).name}")
                try:
                    p.popen.send_signal(sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + 1.0
        for p in live:
            try:
                p.popen.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                pass
            p.poll()

    def stop(self, reason: str = "stopped") -> GraphResult:
        """Stop every node in stop order (motor controller first), wait for each group; the GraphResult."""
        if self.result is not None:
            return self.result
        self._say(f"stopping: {reason}")
        for order in sorted({p.spec.stop_order for p in self.procs.values()}):
            self._stop_group([p for p in self.procs.values() if p.spec.stop_order == order])
        nodes = {name: NodeResult(name, p.spec.kind, p.poll(), p.stats(), str(p.log_path))
                 for name, p in self.procs.items()}
        self.result = GraphResult(reason, tuple(self._stop_sequence), nodes)
        if self._ctx is not None:
            self._ctx.close()
            self._ctx = None
        for r in nodes.values():
            if r.exit_code not in (0, None):
                self._say(f"{r.name} exited {r.exit_code}; last lines of {r.log}:\n{tail(r.log)}")
        return self.result

    def __enter__(self) -> Launcher:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop("interrupted" if exc and exc[0] is KeyboardInterrupt else "context exit")


def tail(path: str | Path, lines: int = 15) -> str:
    """The last lines of a text file ('' if unreadable)."""
    try:
        return "\n".join(Path(path).read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


def run_graph(spec: GraphSpec, duration_s: float | None = None, **launcher_args: Any) -> GraphResult:
    """Start a graph, wait for a death, the duration or Ctrl-C, stop it; the GraphResult."""
    launcher = Launcher(spec, **launcher_args).start()
    try:
        reason = launcher.wait(duration_s)
    finally:
        result = launcher.stop(locals().get("reason", "interrupted"))
    return result
