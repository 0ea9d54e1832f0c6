"""Evaluation of policies in simulation (ground truth allowed here): tracking; impulse, slope, stairs later."""
