"""ROS 2 names and `.msg` definitions derived from the message classes (one definition of each type).

`ros_type(cls)` is "sensor_msgs/msg/JointState"; `msg_definition(cls)` is the `.msg` text; `schema_text(cls)` is
the `ros2msg` schema that MCAP files and Foxglove expect (the type, then each dependency after a `MSG:` line).
"""

from __future__ import annotations

import typing
from typing import Any

_SEP = "=" * 80


def ros_type(cls: type) -> str:
    """ROS 2 type name ("pkg/msg/Name") of an IdlStruct whose DDS name is "pkg::msg::dds_::Name_"."""
    dds = getattr(cls, "__idl_typename__", "")
    parts = dds.split("::")
    if len(parts) != 4 or parts[1] != "msg" or parts[2] != "dds_" or not parts[3].endswith("_"):
        raise TypeError(f"{cls!r} has no ROS 2 DDS type name (want pkg::msg::dds_::Name_, got {dds!r})")
    return f"{parts[0]}/msg/{parts[3][:-1]}"


def _field_type(hint: Any, pkg: str) -> tuple[str, type | None]:
    """The .msg spelling of one field annotation, and the nested message class if any."""
    if hint is str:
        return "string", None
    if hint is bool:
        return "bool", None
    if isinstance(hint, type) and hasattr(hint, "__idl_typename__"):
        name = ros_type(hint)
        p, _, n = name.split("/")
        return (n if p == pkg else f"{p}/{n}"), hint
    args = typing.get_args(hint)
    if len(args) == 2 and isinstance(args[1], str):
        return args[1], None  # Annotated[int, "uint8"] etc.
    if len(args) == 2 and hasattr(args[1], "subtype"):
        holder = args[1]
        inner, nested = _field_type(holder.subtype, pkg)
        if hasattr(holder, "length"):
            return f"{inner}[{holder.length}]", nested
        bound = holder.max_length
        return (f"{inner}[<={bound}]" if bound else f"{inner}[]"), nested
    raise TypeError(f"cannot spell {hint!r} as a ROS 2 field type")


def fields(cls: type) -> list[tuple[str, str, type | None]]:
    """(ros type, field name, nested class) for each field, in order."""
    pkg = ros_type(cls).split("/")[0]
    hints = typing.get_type_hints(cls, include_extras=True)
    out = []
    for name, hint in hints.items():
        if not name.startswith("_"):
            spelled, nested = _field_type(hint, pkg)
            out.append((spelled, name, nested))
    return out


def msg_definition(cls: type) -> str:
    """The `.msg` text of one type (constants first, then fields)."""
    lines = [f"{t} {n}={v}" for t, n, v in getattr(cls, "__ros_constants__", ())]
    lines += [f"{t} {n}" for t, n, _ in fields(cls)]
    return "\n".join(lines) + "\n"


def dependencies(cls: type) -> list[type]:
    """Every nested message type, depth-first, each once (not including `cls`)."""
    out: list[type] = []

    def visit(c: type) -> None:
        for _, _, nested in fields(c):
            if nested is not None and nested not in out:
                out.append(nested)
                visit(nested)

    visit(cls)
    return out


def schema_text(cls: type) -> str:
    """The `ros2msg` schema: the type's definition, then each dependency as `MSG: pkg/Name` sections."""
    parts = [msg_definition(cls)]
    for dep in dependencies(cls):
        p, _, n = ros_type(dep).split("/")
        parts.append(f"{_SEP}\nMSG: {p}/{n}\n{msg_definition(dep)}")
    return "\n".join(parts)
