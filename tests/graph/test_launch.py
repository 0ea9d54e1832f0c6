"""The launcher: graph files, node processes, a death stops the graph in stop order, Ctrl-C, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from slider_stack.graph import launch as L
from slider_stack.graph.commands import dot, wiring


def _write(tmp_path, graph: dict, name: str = "g.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(graph))
    return p


DEMO = {"name": "demo", "nodes": [
    {"name": "talker", "kind": "talker", "params": {"rate_hz": 100}},
    {"name": "relay", "kind": "relay", "stop_order": 0},
    {"name": "fault", "kind": "fault", "params": {"after_s": 1.5, "how": "kill"}},
]}


def _until_active(g: L.Launcher, names, hang_s: float = 60.0) -> bool:
    """Spin the launcher (monitor on) until each named node reports ACTIVE; the time limit is a hang guard."""
    from slider_stack.graph.node import State

    end = time.monotonic() + hang_s
    while time.monotonic() < end:
        if all(n in g.node_status and g.node_status[n].state == State.ACTIVE.value for n in names):
            return True
        g.wait(timeout_s=0.1)
    return False


def test_a_dead_node_stops_the_graph_in_order(tmp_path, domain):
    spec = L.load_graph(_write(tmp_path, DEMO))
    with L.Launcher(spec, run_dir=tmp_path / "run") as g:
        reason = g.wait(timeout_s=60)
    res = g.result
    assert reason == f"node fault exited with {-signal.SIGKILL}"
    assert res.stop_sequence == ("relay", "talker")  # stop_order 0 first; the dead node is not signalled
    assert res.nodes["fault"].exit_code == -signal.SIGKILL and res.nodes["fault"].stats == {}
    for name in ("talker", "relay"):
        r = res.nodes[name]
        assert r.exit_code == 0, L.tail(r.log)
        assert r.stats["stop_reason"] == "SIGINT" and r.stats["state"] == "FINALIZED"
    talker = res.nodes["talker"].stats
    assert talker["timers"][0]["ticks"] > 50 and talker["published"]["joint_states"] > 50
    assert res.nodes["relay"].stats["received"]["joint_states"] > 20  # it heard the talker over DDS
    assert not res.ok


def test_cpus_pin_a_node_process(tmp_path, domain):
    last = max(os.sched_getaffinity(0))
    graph = {"nodes": [{"kind": "talker", "cpus": [last]}, {"name": "free", "kind": "talker"},
                       {"name": "nowhere", "kind": "talker", "cpus": [4096], "required": False}]}
    # stopped once every node is up (not after a fixed 3 s: a loaded host starts them slower)
    with L.Launcher(L.load_graph(_write(tmp_path, graph)), run_dir=tmp_path / "run", monitor=True) as g:
        assert _until_active(g, ("talker", "free", "nowhere")), g.status_table()
    res = g.result
    assert res.nodes["talker"].stats["cpus"] == [last]
    assert res.nodes["free"].stats["cpus"] == sorted(os.sched_getaffinity(0))
    # a CPU this machine lacks: a warning, the node runs anywhere
    assert res.nodes["nowhere"].exit_code == 0 and "not set" in open(res.nodes["nowhere"].log).read()


def test_raising_node_exits_1_through_shutdown(tmp_path, domain):
    graph = {"name": "raise", "nodes": [{"kind": "fault", "params": {"after_s": 0.2, "how": "raise"}},
                                        {"kind": "talker", "required": False}]}
    res = L.run_graph(L.load_graph(_write(tmp_path, graph)), 60, run_dir=tmp_path / "run")
    assert res.reason == "node fault exited with 1"
    assert res.nodes["fault"].stats["error"].startswith("RuntimeError: fault node")
    assert res.nodes["talker"].exit_code == 0


def test_timeout_stops_cleanly_and_bad_params_exit_2(tmp_path, domain):
    graph = {"nodes": [{"kind": "talker"}, {"name": "bad", "kind": "talker", "params": {"rate": 5},
                                            "required": False}]}
    # run_graph's timeout path, timed by the nodes' progress: once the bad node has exited and the good one is up
    g = L.Launcher(L.load_graph(_write(tmp_path, graph)), run_dir=tmp_path / "run", monitor=True).start()
    try:
        assert _until_active(g, ("talker",)), g.status_table()
        end = time.monotonic() + 60.0  # a hang guard
        while g.procs["bad"].poll() is None and time.monotonic() < end:
            g.wait(timeout_s=0.1)
        reason = g.wait(timeout_s=0.2)
    finally:
        res = g.stop(locals().get("reason", "interrupted"))
    assert res.reason == "timeout"
    assert res.nodes["talker"].exit_code == 0
    assert res.nodes["bad"].exit_code == 2 and "rate: unknown key" in open(res.nodes["bad"].log).read()


def test_ctrl_c_on_slider_launch(tmp_path, domain):
    path = _write(tmp_path, {"name": "cc", "nodes": [{"kind": "talker"}, {"kind": "relay"}]})
    # started with SIGINT ignored, as a shell starts a background job: Ctrl-C must still stop the graph
    proc = subprocess.Popen([sys.executable, "-m", "slider_stack.cli", "launch", str(path), "--run-dir",
                             str(tmp_path / "run"), "--status-every", "0.5"], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    lines, active = [], set()
    for line in proc.stdout:  # the status table, until both nodes report ACTIVE
        lines.append(line)
        if "ACTIVE" in line:
            active.add(line.split()[0])
        if active == {"talker", "relay"}:
            break
    proc.send_signal(signal.SIGINT)
    out = "".join(lines) + proc.communicate(timeout=30)[0]
    assert proc.returncode == 0, out
    assert "stopped (interrupted)" in out
    for name in ("talker", "relay"):
        stats = json.loads((tmp_path / "run" / f"{name}.stats.json").read_text())
        assert stats["exit_code"] == 0 and stats["stop_reason"] == "SIGINT"


@pytest.mark.slow
def test_killed_launcher_takes_its_nodes_with_it(tmp_path, domain):
    path = _write(tmp_path, {"nodes": [{"kind": "talker"}]})
    proc = subprocess.Popen([sys.executable, "-m", "slider_stack.cli", "launch", str(path), "--run-dir",
                             str(tmp_path / "run"), "--status-every", "0"], stdout=subprocess.PIPE, text=True)
    line = ""
    while "pid" not in line or "started" not in line:
        line = proc.stdout.readline()
    pid = int(line.split("pid")[1])
    proc.kill()
    proc.wait()
    for _ in range(100):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        os.kill(pid, signal.SIGKILL)
        pytest.fail("node outlived its launcher")


@pytest.mark.parametrize("graph, match", [
    ({"nodes": []}, "non-empty"),
    ({"nodes": [{"name": "x"}]}, "kind"),
    ({"nodes": [{"kind": "talker"}], "extra": 1}, "unknown key"),
    ({"nodes": [{"kind": "talker", "parms": {}}]}, "unknown key"),
    ({"nodes": [{"kind": "talker"}, {"kind": "talker"}]}, "duplicate"),
    ({"nodes": [{"kind": "talker", "stop_order": "first"}]}, "stop_order"),
    ({"nodes": [{"kind": "talker"}], "domain_id": 300}, "domain_id"),
    ({"nodes": [{"kind": "talker", "cpus": "0"}]}, "cpus"),
    ({"nodes": [{"kind": "talker", "cpus": [-1]}]}, "cpus"),
    ([1, 2], "mapping"),
])
def test_bad_graph_files(tmp_path, graph, match):
    with pytest.raises(ValueError, match=match):
        L.load_graph(_write(tmp_path, graph))


def test_broken_yaml_and_missing_file(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("nodes: [kind: talker\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        L.load_graph(p)
    with pytest.raises(FileNotFoundError, match="shipped graphs"):
        L.load_graph(tmp_path / "nope.yaml")


def test_overrides_params_file_and_dot(tmp_path):
    (tmp_path / "t.yaml").write_text("rate_hz: 20\njoints: 3\n")
    spec = L.load_graph(_write(tmp_path, {"nodes": [{"kind": "talker", "params_file": "t.yaml",
                                                     "params": {"joints": 4}}, {"kind": "relay"}]}))
    assert dict(spec.node("talker").params) == {"rate_hz": 20, "joints": 4}
    spec = spec.override("talker", rate_hz=50.0)
    assert spec.node("talker").params["rate_hz"] == 50.0
    with pytest.raises(ValueError, match="no node"):
        spec.override("policy", action_scale=1.0)
    rows = wiring(spec)
    assert ("talker", "out", "joint_states", "sensor_msgs/msg/JointState") in rows
    assert ("relay", "in", "joint_states", "sensor_msgs/msg/JointState") in rows
    text = dot(spec)
    assert text.startswith('digraph "g"') and '"talker" -> "/joint_states";' in text
    assert '"/joint_states" -> "relay";' in text


def test_monitor_shows_lifecycle_rate_and_misses(tmp_path, domain):
    spec = L.graph_from_dict({"name": "mon", "nodes": [{"kind": "talker", "params": {"rate_hz": 50}}]})
    with L.Launcher(spec, run_dir=tmp_path / "run", monitor=True) as g:
        assert _until_active(g, ("talker",)), g.status_table()  # not a fixed 4 s: start-up is slower under load
        table = g.status_table()
    assert g.result.reason == "context exit"
    line = next(x for x in table.splitlines() if x.startswith("talker"))
    assert "ACTIVE" in line and " 50 " in line, table


def test_stop_during_start_up_is_clean(domain, spawn):
    proc = spawn("talker")
    # the interpreter is up, the node is still importing: numpy's core mapped (the first import after the stop
    # handlers go in), not a fixed 0.3 s, which a loaded host can spend before Python runs a line
    end = time.monotonic() + 30.0  # a hang guard
    maps = f"/proc/{proc.pid}/maps"
    while "_multiarray_umath" not in open(maps).read() and time.monotonic() < end:
        time.sleep(0.001)
    proc.send_signal(signal.SIGINT)
    out = proc.communicate(timeout=30)[0].decode()
    assert proc.returncode == 0, out
    assert "Traceback" not in out


@pytest.mark.slow
def test_a_hung_node_is_killed_after_the_stop_timeout(tmp_path, domain):
    spec = L.graph_from_dict({"name": "hang", "nodes": [
        {"kind": "fault", "params": {"after_s": 0.2, "how": "hang"}}, {"kind": "talker"}]})
    with L.Launcher(spec, run_dir=tmp_path / "run", stop_timeout_s=1.0) as g:
        g.wait(timeout_s=4.0)
        t0 = time.monotonic()
    res = g.result
    assert res.nodes["fault"].exit_code == -signal.SIGKILL  # SIGINT, then SIGTERM ignored: SIGKILL
    assert res.nodes["talker"].exit_code == 0
    assert time.monotonic() - t0 < 10


def test_every_dds_socket_of_a_launch_is_on_loopback(tmp_path, domain):
    """The default discovery (LOCALHOST): each node's UDP sockets, read from /proc while the graph runs."""
    from slider_stack.graph.sockets import udp_sockets

    spec = L.load_graph(_write(tmp_path, {"nodes": [{"kind": "talker"}, {"kind": "relay"}]}))
    seen: dict[str, list] = {}
    with L.Launcher(spec, run_dir=tmp_path / "run") as g:
        end = time.monotonic() + 30
        while time.monotonic() < end and not (len(seen) == 2 and all(len(s) >= 3 for s in seen.values())):
            g.wait(timeout_s=0.2)
            for name, p in g.procs.items():
                if p.poll() is None:
                    seen[name] = udp_sockets(p.popen.pid)  # discovery, data and transmit sockets once DDS is up
    assert g.result.ok, {n: L.tail(r.log) for n, r in g.result.nodes.items()}
    assert set(seen) == {"talker", "relay"}
    for name, socks in seen.items():
        assert len(socks) >= 3 and all(s.address == "127.0.0.1" for s in socks), (name, socks)
    ports = sorted(s.port for socks in seen.values() for s in socks)
    # a participant index's unicast discovery port (7400 + 250 d + 10 + 2 i): the first free index, which another
    # process in the same random domain (a shared host runs several test sessions) may have taken
    assert any(7400 + 250 * domain + 10 + 2 * i in ports for i in range(120)), ports
    with pytest.raises(ValueError, match="OFF"):  # processes that could never hear each other
        L.Launcher(spec, run_dir=tmp_path / "off", env={"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"}).start()
