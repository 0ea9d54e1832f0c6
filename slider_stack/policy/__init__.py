"""The policy contract: ``PolicySpec`` (what a policy file was trained with, in its ONNX metadata) and
``PolicyCore`` (the one observation -> policy -> joint targets step the env, the policy node and the lockstep
run). numpy and onnxruntime only: no torch, no simulator."""
