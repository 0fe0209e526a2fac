"""Robot TOML loading: the built-in NACHI and every kind of malformed file."""

import numpy as np
import pytest

from robot.exceptions import InputError, UnsupportedRobotError
from robot.kinematics import ik
from robot.model import builtin_robots, load_robot, robot_from_dh

VALID = """
name = "Test arm"
program_prefix = "T-01"
[dh]
d = [1070, 0, 0, 1300, 0, 0]
a = [340, 910, 200, 0, 0, 0]
alpha = [90, 0, 90, -90, 90, 0]
[joints]
lower = [-180, 0, -120, -180, -240, -180]
upper = [180, 150, 60, 180, 240, 180]
[tool]
xyz = [0, 0, 235]
"""


def test_builtin_nachi_is_table_3_1(nachi):
    assert "nachi_sc300f02" in builtin_robots()
    assert nachi.program_prefix == "SC300F-01"
    assert np.array_equal(nachi.dh[:, 0], [1070, 0, 0, 1300, 0, 0])
    assert np.array_equal(nachi.dh[:, 1], [340, 910, 200, 0, 0, 0])
    assert np.array_equal(nachi.dh[:, 2], [90, 0, 90, -90, 90, 0])
    assert np.array_equal(nachi.tool[:3, 3], [0, 0, 235])
    assert np.array_equal(nachi.joint_stiffness, [2.0e6, 2.0e6, 1.5e6, 0.5e6, 0.5e6, 0.3e6])
    # Table 4.1 with its minus signs restored (J2 chosen as 0..150, see the TOML comments)
    assert np.array_equal(
        nachi.joint_limits, [[-180, 180], [0, 150], [-120, 60], [-180, 180], [-240, 240], [-180, 180]]
    )


def test_load_from_file(tmp_path):
    p = tmp_path / "arm.toml"
    p.write_text(VALID)
    m = load_robot(p)
    assert m.name == "Test arm" and m.program_prefix == "T-01"
    assert np.array_equal(m.joint_sign, np.ones(6))
    p.write_text(VALID + "\n[motion]\ntcp_accel = 2500\ntcp_jerk = 25000\naccuracy_mm = [1, 2, 3, 4, 5, 6, 7, 8]\n")
    m = load_robot(p)  # the motion model's limits, and the zones the writer's levels stand for
    assert (m.tcp_accel, m.tcp_jerk, m.accuracy_mm) == (2500.0, 25000.0, (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0))


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda s: s.replace('name = "Test arm"\n', ""), "missing key 'name'"),
        (
            lambda s: s.replace("d = [1070, 0, 0, 1300, 0, 0]", "d = [1070, 0, 0, 1300, 0]"),
            "dh.d must be a list of 6 numbers",
        ),
        (lambda s: s.replace("a = [340,", 'a = ["x",'), "dh.a must hold only numbers"),
        (
            lambda s: s.replace("lower = [-180, 0,", "lower = [-180, 200,"),
            r"joints.lower\[1\] = 200 must be below joints.upper\[1\] = 150",
        ),
        (lambda s: s.replace("[tool]", "[tool]\nxzy = [0, 0, 1]"), "unknown key 'tool.xzy'"),
        (lambda s: "speed = 3\n" + s, "unknown key 'speed'"),
        (lambda s: s.replace("[joints]", "[joints]\nsign = [1, 1, 2, 1, 1, 1]"), "joints.sign must hold only 1 or -1"),
        (lambda s: s.replace("alpha = [90", "alpha = [9"), None),
        (lambda s: s.replace("[dh]", "[dh"), "invalid TOML"),
        (lambda s: s + "\n[motion]\ntcp_accel = -5\n", "motion.tcp_accel must be a positive number"),
        (lambda s: s + "\n[motion]\ntcp_jerk = true\n", "motion.tcp_jerk must be a positive number"),
        (lambda s: s + "\n[motion]\njoint_accel = [1, 1, 0, 1, 1, 1]\n", "motion.joint_accel must be positive"),
        (
            lambda s: s + "\n[motion]\naccuracy_mm = [0.1, 0.5, 1, 1, 5, 10, 25, 50]\n",
            "motion.accuracy_mm must be 8 increasing zone sizes",
        ),
        (
            lambda s: s + "\n[motion]\naccel_levels = [1, 0.8, 1.5, 0.2]\n",
            r"motion.accel_levels must be factors in \(0, 1\]",
        ),
        (lambda s: s + "\n[motion]\njerk = 5\n", "unknown key 'motion.jerk'"),
    ],
)
def test_bad_files_name_the_file_and_key(tmp_path, edit, message):
    p = tmp_path / "bad.toml"
    p.write_text(edit(VALID))
    if message is None:  # loads, but the closed-form IK must refuse the geometry clearly
        m = load_robot(p)
        with pytest.raises(UnsupportedRobotError, match="alpha1 = 9 deg"):
            ik(m, np.eye(4))
        return
    with pytest.raises(InputError, match=message) as info:
        load_robot(p)
    assert str(p) in str(info.value)


def test_unknown_robot_name():
    with pytest.raises(InputError, match="unknown robot 'nachi_sc999'"):
        load_robot("nachi_sc999")


def test_sign_and_offset_convention(nachi):
    flipped = robot_from_dh(
        "flipped",
        nachi.dh[:, 0],
        nachi.dh[:, 1],
        nachi.dh[:, 2],
        theta_offset=[0, 90, 0, 0, 0, 0],
        sign=[1, -1, 1, 1, 1, 1],
    )
    q = np.array([10.0, 20, -30, 40, 50, 60])
    theta = flipped.to_dh(q)
    assert np.allclose(np.degrees(theta), [10, 70, -30, 40, 50, 60])
    assert np.allclose(flipped.from_dh(theta), q)
