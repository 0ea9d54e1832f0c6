"""The robot description: loads, validates, and names the broken field."""

from pathlib import Path

import pytest

from slider_stack.robot import description as D


def test_default_loads_with_facts() -> None:
    d = D.default()
    assert d.joint_names[:5] == ("right_hip_roll", "right_hip_pitch", "right_slide", "right_foot_roll",
                                 "right_foot_pitch")
    assert d.total_mass("measured") == pytest.approx(15.78, abs=0.01)
    assert d.total_mass("cad") == pytest.approx(11.98, abs=0.01)
    assert d.motor("right_roll").can_id == 1 and d.motor("left_pitch").can_id == 10
    assert d.motor("right_slide").direction == -1  # the right slide motor is mounted reversed
    assert d.substeps == 10


def _broken(tmp_path: Path, old: str, new: str) -> Path:
    text = D.default_path().read_text()
    assert old in text
    p = tmp_path / "robot.toml"
    p.write_text(text.replace(old, new, 1))
    return p


@pytest.mark.parametrize(
    "old,new,field",
    [
        ('limits = [-1.57, 0.35]', 'limits = [0.5, 0.35]', "joints[right_hip_roll].limits"),
        ('model = "AK80-80"', 'model = "AK99-1"', "motors[right_roll].model"),
        ('name = "left_slide"\nkind', 'name = "left_slid"\nkind', "missing joint"),
        ("slide_ratio = 0.0085", "slide_ratio = -1", "slide_ratio"),
        ("can_id = 2\n", "can_id = 1\n", "can_id"),
        ("crank_mm = 40.0", "crank_mm = \"forty\"", "ankle.crank_mm"),
        # an MIT reply carries the motor id in one byte: 1..255, and a bool is not an id
        ("can_id = 2\n", "can_id = 256\n", "motors[right_pitch].can_id: must be >= 1 and <= 255"),
        ("can_id = 2\n", "can_id = true\n", "motors[right_pitch].can_id: must be an integer, got True"),
        ("p_max = 12.5", "p_max = -12.5", "p_max: must be > 0"),
        # unknown keys are refused, with the nearest known one
        ("slide_ratio = 0.0085", "torso_masss = 3.0\nslide_ratio = 0.0085", "torso_masss: unknown key"),
        ('name = "right_hip_roll"\n', 'name = "right_hip_roll"\nfited = {kp = 10.0}\n',
         "joints[right_hip_roll].fited: unknown key (did you mean 'fitted'?)"),
    ],
)
def test_broken_file_names_field(tmp_path: Path, old: str, new: str, field: str) -> None:
    with pytest.raises(D.DescriptionError) as e:
        D.load(_broken(tmp_path, old, new))
    assert field in str(e.value) and str(tmp_path) in str(e.value)


def test_not_toml(tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_text("this is = = not toml")
    with pytest.raises(D.DescriptionError, match="not valid TOML"):
        D.load(p)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        D.load(tmp_path / "nope.toml")


def test_overlay_merges_by_name(tmp_path: Path) -> None:
    ov = tmp_path / "overlay.toml"
    ov.write_text('slide_ratio = 0.013\n[[motors]]\nname = "right_pitch"\nkp = 60.0\n')
    d = D.load(overlay=ov)
    assert d.slide_ratio == 0.013 and d.motor("right_pitch").kp == 60.0
    assert d.motor("left_pitch").kp == 50.0
