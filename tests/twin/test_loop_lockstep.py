"""The deployed control loop component walking the twin's physics in lockstep (no thread, no wall clock)."""

from __future__ import annotations

import json

import numpy as np

from slider_stack.hardware.can.emulator import Faults
from slider_stack.twin import loop_lockstep as L


def test_the_composed_loop_walks_the_twin_in_lockstep() -> None:
    r = L.run("policies/walk.onnx", L.LoopWalkConfig(seconds=4.0))
    assert r["falls"] == 0 and r["mode"] == "run" and r["reason"] == ""
    assert r["distance_m"] >= 0.8 * r["commanded_distance_m"]
    assert r["policy_steps"] == 200 and r["rejected_goals"] == 0 and r["skipped_stale"] == 0


def test_a_silent_bus_mid_walk_disables_every_motor(monkeypatch) -> None:
    """The same run with can1's motors silent from the first walking tick: the safety core's staleness check
    latches and the loop disables every motor (the emulated motors themselves say so)."""
    seen = {}
    real = L.plant_io

    def plant_io(plant, clock, reply_delay_s):  # silence can1 once the policy walks
        io = real(plant, clock, reply_delay_s)
        write = io.write

        def silencing_write(out):
            if plant.t > 3.0 and not seen:
                seen["t"] = plant.t
                for m in plant.desc.motors:
                    if m.bus == "can1":
                        plant.banks["can1"].set_faults(m.name, Faults(silent=True))
            return write(out)

        io.write = silencing_write
        return io

    monkeypatch.setattr(L, "plant_io", plant_io)
    r = L.run("policies/walk.onnx", L.LoopWalkConfig(seconds=1.0))
    assert seen and r["mode"] == "error" and "stale" in r["reason"]


def test_lockstep_loop_command_prints_one_json_object(capsys) -> None:
    from slider_stack.cli import main

    assert main(["lockstep", "--loop", "--seconds", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["falls"] == 0 and out["policy_steps"] == 50 and np.isfinite(out["distance_m"])
