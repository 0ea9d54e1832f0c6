"""slider-stack: the whole software stack for the sim-to-real transfer of a learned SLIDER walking policy."""

from slider_stack.sim.registration import register_envs

__version__ = "0.1.0"


def _register_gym_envs() -> None:
    """Register the Gymnasium envs (Slider-Walk-v0 ...) when gymnasium is installed; imports no MuJoCo."""
    try:
        register_envs()
    except ImportError:  # gymnasium missing: the deployed stack does not need the envs
        pass


_register_gym_envs()
