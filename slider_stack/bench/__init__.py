"""Benchmarks: one module per `slider bench NAME`, each defining ``run(args) -> dict`` (and optionally
``add_arguments(parser)`` and a one-line module docstring used as help). The result is printed as one JSON
object on the last line of stdout, with the machine it ran on."""
