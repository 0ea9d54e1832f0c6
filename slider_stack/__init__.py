"""slider-stack: the whole software stack for the sim-to-real transfer of a learned SLIDER walking policy."""

__version__ = "0.1.0"
