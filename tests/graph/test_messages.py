"""Every message type's CDR bytes equal the reference ROS 2 serializer's (rosbags), both directions."""

from __future__ import annotations

import random
import typing

import numpy as np
import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from slider_stack.graph import cdr, rosidl
from slider_stack.graph import messages as M

NUMPY = {"float64": np.float64, "float32": np.float32, "int32": np.int32, "uint32": np.uint32, "uint8": np.uint8,
         "uint64": np.uint64, "int8": np.int8}


@pytest.fixture(scope="module")
def store():
    ts = get_typestore(Stores.ROS2_HUMBLE)
    add = {}
    for cls in M.SLIDER:
        add.update(get_types_from_msg(rosidl.msg_definition(cls), rosidl.ros_type(cls)))
    ts.register(add)
    return ts


def _value(ros: str, nested: type | None, rng: random.Random):
    base = ros.split("[")[0]
    if "[" in ros:
        n = int(ros.split("[")[1].rstrip("]")) if ros.split("[")[1] != "]" else rng.randint(0, 4)
        return [_value(base, nested, rng) for _ in range(n)]
    if nested is not None:
        return sample(nested, rng)
    if base == "string":
        return rng.choice(["", "a", "base_link", "right_hip_roll", "ünï"])
    if base == "bool":
        return rng.random() < 0.5
    if base.startswith("float"):
        v = rng.uniform(-1e3, 1e3)
        return float(np.float32(v)) if base == "float32" else v
    if base == "uint8":
        return rng.randint(0, 255)
    if base in ("uint32", "uint64"):
        return rng.randint(0, 2**31)
    return rng.randint(-2**31, 2**31 - 1)


def sample(cls: type, rng: random.Random):
    """An instance of `cls` with random field values."""
    return cls(**{name: _value(t, nested, rng) for t, name, nested in rosidl.fields(cls)})


def to_rosbags(ts, obj):
    """The rosbags message equal to an IdlStruct instance."""
    cls = type(obj)
    kwargs = {}
    for t, name, nested in rosidl.fields(cls):
        v = getattr(obj, name)
        base = t.split("[")[0]
        if "[" in t and nested is not None:
            v = [to_rosbags(ts, x) for x in v]
        elif "[" in t and base in NUMPY:
            v = np.array(v, dtype=NUMPY[base])
        elif nested is not None:
            v = to_rosbags(ts, v)
        kwargs[name] = v
    return ts.types[rosidl.ros_type(cls)](**kwargs)


@pytest.mark.parametrize("cls", M.ALL, ids=lambda c: c.__name__)
def test_bytes_identical_to_rosbags(store, cls):
    rng = random.Random(hash(cls.__name__) & 0xFFFF)
    for _ in range(20):
        msg = sample(cls, rng)
        ref = bytes(store.serialize_cdr(to_rosbags(store, msg), rosidl.ros_type(cls)))
        ours = msg.serialize()
        assert ours == ref, f"{cls.__name__}: {ours.hex()} != {ref.hex()}"
        assert cls.deserialize(ref) == msg


@pytest.mark.parametrize("cls", M.STANDARD, ids=lambda c: c.__name__)
def test_standard_definitions_match_ros(store, cls):
    """Our field names and types are ROS 2 Humble's, in order."""
    _, fields = store.fielddefs[rosidl.ros_type(cls)]
    assert [n for n, _ in fields] == [n for _, n, _ in rosidl.fields(cls)]


def test_dds_type_and_ros_names():
    assert M.JointState.__idl_typename__ == "sensor_msgs::msg::dds_::JointState_"
    assert rosidl.ros_type(M.MotorState) == "slider_msgs/msg/MotorState"
    with pytest.raises(TypeError, match="ROS 2 DDS type name"):
        rosidl.ros_type(int)


def test_schema_text_lists_dependencies_once():
    text = rosidl.schema_text(M.Odometry)
    assert text.startswith("std_msgs/Header header\nstring child_frame_id\n")
    assert text.count("MSG: std_msgs/Header") == 1
    assert "MSG: geometry_msgs/Quaternion" in text and "float64[36] covariance" in text
    assert "uint8 ENABLED=1" in rosidl.msg_definition(M.ControllerStatus)


@pytest.mark.parametrize("cls", cdr.ARRAY_TYPES, ids=lambda c: c.__name__)
def test_fast_codec_identical_to_reference(store, cls):
    codec = cdr.codec(cls)
    rng = np.random.default_rng(3)
    for n in (0, 1, 3, 10, 10):
        names = [f"j{i}" * (i + 1) for i in range(n)]
        arrays = {}
        for fname, dtype in codec.field_dtypes:
            size = n if fname != "effort" else int(rng.integers(0, n + 1))
            arrays[fname] = (rng.uniform(0, 100, size)).astype(dtype)
        stamp = int(rng.integers(0, 2**60))
        data = codec.encode(stamp, names, "base", **arrays)
        msg = cls(header=M.Header(M.Time.from_ns(stamp), "base"), name=names,
                  **{k: v.tolist() for k, v in arrays.items()})
        assert data == bytes(store.serialize_cdr(to_rosbags(store, msg), rosidl.ros_type(cls)))
        assert data == msg.serialize()
        back = codec.decode(data)
        assert back.stamp_ns == stamp and back.names == tuple(names) and back.frame_id == "base"
        for k, v in arrays.items():
            np.testing.assert_array_equal(back[k], v)
        assert codec.to_message(back) == msg


def test_fast_codec_decodes_generic_bytes_with_changing_names():
    codec = cdr.codec(M.JointState)
    for names in (["a"], ["a"], ["bb", "c"], ["a"]):
        m = M.JointState(header=M.Header(M.Time(5, 6), "x"), name=names, position=[1.0] * len(names))
        back = codec.decode(m.serialize())
        assert back.names == tuple(names) and back.stamp_ns == 5_000_000_006
        assert back["position"].tolist() == [1.0] * len(names) and len(back["effort"]) == 0


@pytest.mark.parametrize("bad", [b"", b"\x00\x01\x00\x00", b"\x01\x01\x00\x00" + b"\x00" * 40,
                                 b"\x00\x01\x00\x00" + b"\x00" * 8 + b"\xff\xff\xff\x7f" + b"\x00" * 12])
def test_fast_codec_rejects_garbage(bad):
    with pytest.raises(ValueError):
        cdr.codec(M.JointState).decode(bad)


def test_fast_codec_rejects_truncation():
    data = cdr.codec(M.JointState).encode(1, ["a", "b"], position=np.ones(2))
    for cut in range(20, len(data) - 1, 3):
        with pytest.raises(ValueError):
            cdr.codec(M.JointState).decode(data[:cut])


def test_fast_codec_argument_errors():
    with pytest.raises(TypeError, match="no fixed-layout codec"):
        cdr.codec(M.Imu)
    with pytest.raises(ValueError, match="no field"):
        cdr.codec(M.JointState).encode(0, ["a"], positions=[1.0])
    with pytest.raises(ValueError, match="1-D"):
        cdr.codec(M.JointState).encode(0, ["a"], position=np.ones((1, 1)))


def test_fields_helper_covers_hints():
    hints = typing.get_type_hints(M.Imu, include_extras=True)
    assert [n for _, n, _ in rosidl.fields(M.Imu)] == list(hints)


@pytest.mark.parametrize("cls", cdr.FLAT_TYPES, ids=lambda c: c.__name__)
def test_flat_codec_identical_to_reference(store, cls):
    codec = cdr.FlatCodec(cls)
    rng = random.Random(7)
    for _ in range(10):
        msg = sample(cls, rng)
        msg.header.stamp.nanosec %= 1_000_000_000  # a valid Time (the random filler goes beyond)
        ref = bytes(store.serialize_cdr(to_rosbags(store, msg), rosidl.ros_type(cls)))
        flat = codec.decode(ref)
        assert flat.stamp_ns == msg.header.stamp.to_ns() and flat.strings[0] == msg.header.frame_id
        assert codec.encode(flat.stamp_ns, flat.strings, flat.values) == ref


def test_flat_codec_slices_name_the_fields():
    c = cdr.FlatCodec(M.Odometry)
    o = M.Odometry(header=M.Header(M.Time(1, 2), "odom"), child_frame_id="base_link")
    o.pose.pose.position.z, o.twist.twist.angular.y, o.pose.covariance[35] = 0.7, -0.3, 9.0
    m = c.decode(o.serialize())
    assert m.strings == ("odom", "base_link") and c.size == 85
    assert m["pose.pose.position"].tolist() == [0.0, 0.0, 0.7] and m["pose.pose.orientation.w"][0] == 1.0
    assert m["twist.twist.angular"].tolist() == [0.0, -0.3, 0.0] and m["pose.covariance"][35] == 9.0
    with pytest.raises(ValueError, match="cut short"):
        c.decode(o.serialize()[:-8])
    with pytest.raises(ValueError, match="strings"):
        c.encode(0, ["odom"], m.values)
    with pytest.raises(ValueError, match="85 float64"):
        c.encode(0, ["odom", "b"], m.values[:3])
    with pytest.raises(TypeError, match="flat codec"):
        cdr.FlatCodec(M.JointState)


def test_exported_interface_package_parses_as_ros2(tmp_path):
    from slider_stack.graph.commands import export_msgs

    paths = export_msgs(tmp_path)
    root = tmp_path / "slider_msgs"
    assert (root / "package.xml").read_text().count("<member_of_group>rosidl_interface_packages") == 1
    assert "rosidl_generate_interfaces" in (root / "CMakeLists.txt").read_text()
    for cls in M.SLIDER:
        name = rosidl.ros_type(cls)
        text = (root / "msg" / f"{name.split('/')[-1]}.msg").read_text()
        parsed = get_types_from_msg(text, name)[name]
        assert [n for n, _ in parsed[1]] == [n for _, n, _ in rosidl.fields(cls)]
    assert len(paths) == len(M.SLIDER) + 2
