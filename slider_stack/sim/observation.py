"""The policy observation; it lives in ``slider_stack.policy.observation`` (the policy contract), named here too
so the environment's code and tests read it where they always did."""

from slider_stack.policy.observation import (  # noqa: F401
    CLOCK_SIZE, COMMAND_SIZE, FRAME_SIZE, HEIGHT, LINVEL, N_JOINTS, advance_phase, gait_clock, initial_history,
    observation, observation_layout, observation_size, push_history, state_frame,
)
