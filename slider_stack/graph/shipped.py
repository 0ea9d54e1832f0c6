"""The graph files shipped with the package (light: `slider --help` lists them without loading DDS)."""

from __future__ import annotations

from pathlib import Path

GRAPHS_DIR = Path(__file__).parent / "graphs"
# shipped graph folders: the graph package's (robot, policy_check) and the twin's (twin, kept with `slider walk`)
GRAPH_DIRS = (GRAPHS_DIR, Path(__file__).parent.parent / "twin" / "graphs")


def shipped_graphs() -> list[str]:
    """Names of the graph files shipped with the package."""
    return sorted({f.stem for d in GRAPH_DIRS for f in d.glob("*.yaml")})
