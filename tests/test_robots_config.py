"""Robot configs: every shipped config loads; broken ones fail with file, key and what is allowed."""
from pathlib import Path

import numpy as np
import pytest

import robots
from robots.config import CONFIG_DIR, load_config

PAPER_ROBOTS = ("franka_panda", "kinova_gen3_7dof", "kinova_gen3_6dof")


def test_available_has_the_paper_robots():
    names = robots.available()
    for n in PAPER_ROBOTS:
        assert n in names


@pytest.mark.parametrize("name", robots.available())
def test_load_contract(name):
    r = robots.load(name)
    assert r.name == name
    assert r.utensil_joints == ("utensil_pitch", "utensil_roll")
    m = r.model
    for j in r.arm_joints + r.utensil_joints:
        assert m.joint(j).id >= 0
    assert m.site("flange").id >= 0 and m.site("fork_tip").id >= 0
    assert len(r.arm_joints) == len(r.config.home)
    # The pitch joint is limited to +-pi/2 and the roll joint is continuous.
    jp, jr = m.joint("utensil_pitch"), m.joint("utensil_roll")
    assert np.allclose(m.jnt_range[jp.id], [-np.pi / 2, np.pi / 2]) and m.jnt_limited[jp.id]
    assert not m.jnt_limited[jr.id]


def test_unknown_robot_lists_available():
    with pytest.raises(robots.UnknownRobotError) as e:
        robots.load("kuka_iiwa")
    msg = str(e.value)
    assert "kuka_iiwa" in msg and "franka_panda" in msg and "kinova_gen3_7dof" in msg


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    return p


def _base_text() -> str:
    return (CONFIG_DIR / "kinova_gen3_7dof.toml").read_text().replace(
        'path = "../models/kinova_gen3_7dof/gen3_7dof.xml"', f'path = "{(CONFIG_DIR.parent / "models/kinova_gen3_7dof/gen3_7dof.xml").as_posix()}"')


def test_malformed_toml_names_file(tmp_path):
    p = _write(tmp_path, "kinova_gen3_7dof", "name = [unclosed")
    with pytest.raises(robots.RobotConfigError) as e:
        load_config(p)
    assert str(p) in str(e.value) and "TOML" in str(e.value)


def test_missing_key_names_key(tmp_path):
    text = _base_text().replace('flange = "end_effector_link"\n', "")
    with pytest.raises(robots.RobotConfigError) as e:
        load_config(_write(tmp_path, "kinova_gen3_7dof", text))
    assert "arm.flange" in str(e.value) and "missing" in str(e.value)


def test_wrong_length_names_key_and_count(tmp_path):
    text = _base_text().replace("velocity = [1.3963, 1.3963, 1.3963, 1.3963, 1.2218, 1.2218, 1.2218]",
                                "velocity = [1.3963, 1.3963]")
    with pytest.raises(robots.RobotConfigError) as e:
        load_config(_write(tmp_path, "kinova_gen3_7dof", text))
    assert "limits.velocity" in str(e.value) and "7 values" in str(e.value)


def test_unknown_key_is_rejected_not_swallowed(tmp_path):
    text = _base_text().replace("[arm]\n", "[arm]\nflang = 'typo'\n")
    with pytest.raises(robots.RobotConfigError) as e:
        load_config(_write(tmp_path, "kinova_gen3_7dof", text))
    assert "flang" in str(e.value) and "allowed" in str(e.value)


def test_bad_enum_lists_allowed(tmp_path):
    text = _base_text().replace('mount = "flange"', 'mount = "ceiling"')
    with pytest.raises(robots.RobotConfigError) as e:
        load_config(_write(tmp_path, "kinova_gen3_7dof", text))
    assert "camera.mount" in str(e.value) and "fixed" in str(e.value) and "flange" in str(e.value)


def test_home_outside_limits(tmp_path):
    text = _base_text().replace("home = [0.004208, -0.128537,", "home = [0.004208, 3.0,")
    with pytest.raises(robots.RobotConfigError) as e:
        load_config(_write(tmp_path, "kinova_gen3_7dof", text))
    assert "arm.home" in str(e.value) and "joint_2" in str(e.value)


def test_no_silent_default_for_safety_limits(tmp_path):
    text = _base_text().replace("jerk = [40.0, 40.0, 40.0, 40.0, 80.0, 80.0, 80.0]\n", "", 1)
    with pytest.raises(robots.RobotConfigError) as e:
        load_config(_write(tmp_path, "kinova_gen3_7dof", text))
    assert "limits.jerk" in str(e.value)


def test_missing_model_file_names_it(tmp_path):
    text = _base_text().replace("gen3_7dof.xml", "does_not_exist.xml")
    p = _write(tmp_path, "kinova_gen3_7dof", text)
    with pytest.raises(robots.ModelFileError) as e:
        robots.load(str(p))
    assert "does_not_exist.xml" in str(e.value)


def test_unknown_joint_lists_model_joints(tmp_path):
    text = _base_text().replace('"joint_7"]', '"joint_8"]')
    p = _write(tmp_path, "kinova_gen3_7dof", text)
    with pytest.raises(robots.RobotConfigError) as e:
        robots.load(str(p))
    assert "joint_8" in str(e.value) and "joint_7" in str(e.value)


def test_a_limits_error_names_the_joint_not_an_index(tmp_path):
    text = _base_text().replace("position_min = [-inf, -2.24,", "position_min = [-inf, 2.5,", 1)
    with pytest.raises(robots.RobotConfigError) as e:
        load_config(_write(tmp_path, "kinova_gen3_7dof", text))
    msg = str(e.value)
    assert "joint_2 (entry 2 of 7)" in msg and "joint 1" not in msg
    text = _base_text().replace("position_min = [-1.5707963267948966, -inf]", "position_min = [2.0, -inf]")
    with pytest.raises(robots.RobotConfigError, match="joint utensil_pitch"):
        load_config(_write(tmp_path, "kinova_gen3_7dof", text))


def test_a_joint_missing_from_a_urdf_model_hints_at_fixed_joints(tmp_path):
    text = (CONFIG_DIR / "franka_panda.toml").read_text()
    assert 'source = "example-robot-data"' in text
    text = text.replace('"panda_joint7"', '"panda_joint8"', 1)
    p = _write(tmp_path, "franka_panda", text)
    with pytest.raises(robots.RobotConfigError, match="declares fixed is merged into its parent link"):
        robots.load(str(p))


def test_devices_table_picks_the_bridge_links_and_refuses_unknown_ones(tmp_path):
    assert load_config(CONFIG_DIR / "kinova_gen3_7dof.toml").devices.ft == "ati_can"  # the default
    text = _base_text() + '\n[devices]\nft = "netft"\nft_address = "10.0.0.7"\n'
    dev = load_config(_write(tmp_path, "kinova_gen3_7dof", text)).devices
    assert (dev.ft, dev.ft_address, dev.ft_port, dev.ft_calinfo_port, dev.utensil) == ("netft", "10.0.0.7", 49152, 49151, "odrive")
    text = _base_text() + '\n[devices]\nutensil = "dynamixel"\nutensil_port = "/dev/ttyACM0"\nutensil_mode = "position"\n'
    dev = load_config(_write(tmp_path, "kinova_gen3_7dof", text)).devices
    assert (dev.utensil, dev.utensil_port, dev.utensil_mode) == ("dynamixel", "/dev/ttyACM0", "position")
    for bad, msg in [('ft = "netf"', "devices.ft"), ('utensil = "dynamixl"', "allowed: odrive, dynamixel"),
                     ('utensil_mode = "current"', "allowed: velocity, position"),
                     ('ft_port = 70000', "devices.ft_port"), ('ftport = 1', "unknown keys ['ftport']")]:
        with pytest.raises(robots.RobotConfigError) as e:
            load_config(_write(tmp_path, "kinova_gen3_7dof", _base_text() + f"\n[devices]\n{bad}\n"))
        assert msg in str(e.value)


def test_the_utensil_wrist_is_capped_at_flairs_speeds_unless_the_drive_limit_is_chosen(tmp_path):
    # FLAIR's wrist controller saturates at 0.8 rad/s pitch, 1.0 rad/s roll: every shipped robot
    # defaults to those caps; the drives' own limit (the xacro's 8.4 rad/s) is an explicit choice
    for name in robots.available():
        r = robots.load(name)
        assert r.config.utensil_speed is robots.UtensilSpeed.FLAIR
        assert list(r.limits.velocity[-2:]) == [0.8, 1.0], name
    fast = robots.load("kinova_gen3_7dof", utensil_speed="drive")
    assert fast.config.utensil_speed is robots.UtensilSpeed.DRIVE and list(fast.limits.velocity[-2:]) == [8.4, 8.4]
    assert list(robots.load("kinova_gen3_7dof").limits.velocity[-2:]) == [0.8, 1.0]  # the cache keeps both apart
    cfg = load_config(_write(tmp_path, "kinova_gen3_7dof", _with_utensil_key(_base_text(), 'speed = "drive"')))
    assert list(cfg.utensil_limits.velocity) == [8.4, 8.4]
    with pytest.raises(robots.RobotConfigError, match="allowed: flair, drive"):
        load_config(_write(tmp_path, "kinova_gen3_7dof", _with_utensil_key(_base_text(), 'speed = "fast"')))
    slow = _base_text().replace("drive_velocity = [8.4, 8.4]", "drive_velocity = [0.5, 8.4]")
    with pytest.raises(robots.RobotConfigError, match="utensil_pitch: the drive's limit 0.5 rad/s is below"):
        load_config(_write(tmp_path, "kinova_gen3_7dof", slow))
    with pytest.raises(ValueError, match="allowed: flair, drive"):
        robots.load("kinova_gen3_7dof", utensil_speed="fast")


def _with_utensil_key(text: str, line: str) -> str:
    """The config text with ``line`` added to its [utensil] table."""
    head = "\n[utensil]\n"
    assert head in text
    return text.replace(head, head + line + "\n", 1)
