"""System identification: excite a hung-up SLIDER, record, and fit the MuJoCo model to the recording.

- ``excitation``: safe chirp + step trajectories within the joint limits and motor speed limits.
- ``recording``: the recording (commands and responses at the motor rate), validated; parquet and MCAP I/O.
- ``sources``: where recordings come from (the MuJoCo model with its base fixed; later the motor controller).
- ``rollout``: named model parameters and batched replay of recorded commands over ``mujoco.batch``.
- ``estimators``: the report's Algorithm 2 (random search), CMA-ES, scipy and MuJoCo least squares.
- ``fit``: checks, fitting, the robot-description overlay; ``plots``: Figure-8 style plots.
"""
