"""The composed control loop: one process, one thread, read -> update -> write every motor period.

``core.LoopCore`` (FK, estimator, policy, IK, safety; pure with an injected clock), ``loop.ControlLoop`` (the
thread, the buses, the handoff ring), ``shm`` (the shared memory to its DDS bridge), ``watchdog`` (the heartbeat
and the external watchdog that disables the motors when the loop's process dies), ``lockstep`` (emulated motors
and IMU lines on an injected clock, for the fault drills), ``timing`` (per-stage timers). The policy step is
``policy.core.PolicyCore``, the one the env, the policy node and the lockstep run too.
"""
