"""Motion as the controller runs it (issue 36): the motion model against ruckig (a second library) and
closed forms written here, the blend of A= against its geometric definition, the screw's lag against
scipy's ODE solver, and the bead along a square's corners before and after the screw follows the robot."""

import numpy as np
import pytest
from ruckig import InputParameter, Result, Ruckig, Trajectory
from scipy.integrate import solve_ivp

from postproc.bead import plan_screw, simulate_flow
from robot.model import load_robot
from robot.trajectory import MotionLimits, blends, profile

LIM = MotionLimits.of(load_robot("nachi_sc300f02"))
A, J = LIM.accel, LIM.jerk


def ramp_t(dv):
    """A jerk-limited speed change's time (zero acceleration at both ends), written out."""
    dv = abs(dv)
    return dv / A + A / J if dv >= A * A / J else 2.0 * np.sqrt(dv / J)


def ramp_d(v0, v1):
    return 0.5 * (v0 + v1) * ramp_t(v1 - v0)


def straight(points, speed, zone, stops=()):
    n = len(points)
    stop = np.zeros(n, dtype=bool)
    stop[list(stops)] = True
    return profile(
        np.asarray(points, float), np.zeros((n, 6)), np.r_[0.0, speed], np.zeros(n, bool), np.full(n, zone), stop, LIM
    )


def ruckig_rest_to_rest(length, v):
    otg, inp, traj = Ruckig(1), InputParameter(1), Trajectory(1)
    inp.current_position, inp.target_position = [0.0], [length]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [A], [J]
    assert otg.calculate(inp, traj) == Result.Working
    return traj.duration


@pytest.mark.parametrize("length, v", [(100, 50), (100, 300), (5, 50), (0.5, 20), (1000, 400), (30, 150)])
def test_a_move_from_rest_to_rest_takes_ruckigs_time_optimal_profile(length, v):
    p = straight([[0, 0, 0], [length, 0, 0]], [float(v)], 0.0)
    assert p.seconds[1] == pytest.approx(ruckig_rest_to_rest(float(length), float(v)), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("v", [20.0, 100.0, 250.0, 400.0])
def test_a_cruising_straight_track_takes_the_closed_form_time(v):
    length = 800.0
    p = straight([[0, 0, 0], [length, 0, 0]], [v], 0.0)
    ramp = v / A + A / J if v >= A * A / J else 2.0 * np.sqrt(v / J)  # up and down: L/v + one ramp's time
    assert p.seconds[1] == pytest.approx(length / v + ramp, rel=1e-12)


def test_the_profile_holds_its_limits_and_integrates_to_its_path():
    rng = np.random.default_rng(3)
    pts = np.cumsum(rng.uniform(-1, 1, (60, 3)) * [40, 40, 2], axis=0)
    p = straight(pts, rng.uniform(20, 300, 59), 5.0, stops=[20, 41])
    for k in range(1, 60):
        t = np.linspace(0.0, p.seconds[k], 4001)
        s, v, acc = p.state(np.full(len(t), k), t)
        h = t[1] - t[0]
        assert s[-1] == pytest.approx(p.length_mm[k], rel=1e-9, abs=1e-9)
        assert np.allclose(np.diff(s) / h, 0.5 * (v[1:] + v[:-1]), atol=1e-6 * (1 + v.max()))  # ds/dt = v
        assert np.allclose(np.diff(v) / h, 0.5 * (acc[1:] + acc[:-1]), atol=A * 1e-3)  # dv/dt = a
        assert np.all(np.abs(acc) <= A * (1 + 1e-9)) and np.all(np.abs(np.diff(acc)) / h <= J * (1 + 1e-6))
        assert v.max() <= max(p.v_cruise[k], p.v_in[k], p.v_out[k]) * (1 + 1e-12)
        assert v[0] == pytest.approx(p.v_in[k]) and v[-1] == pytest.approx(p.v_out[k], abs=1e-9)
    assert p.v_out[20] == 0 and p.v_out[41] == 0 and p.v_out[-1] == 0


@pytest.mark.parametrize("turn_deg", [10.0, 60.0, 90.0, 135.0, 170.0])
@pytest.mark.parametrize("zone", [0.5, 5.0, 50.0])
def test_the_blend_of_A_is_the_arc_tangent_to_both_lines_inside_its_zone(turn_deg, zone):
    phi = np.radians(turn_deg)
    corner = np.array([100.0, 20.0, 5.0])
    u_in = np.array([1.0, 0.0, 0.0])
    u_out = np.array([np.cos(phi), np.sin(phi), 0.0])
    pts = np.array([corner - 60.0 * u_in, corner, corner + 80.0 * u_out])
    d, R, turn = blends(pts, np.full(3, zone), np.zeros(3, bool))
    expect_d = min(zone, 30.0, 40.0)  # the zone, at most half of either move
    assert d[1] == pytest.approx(expect_d) and turn[1] == pytest.approx(phi)
    # the geometric definition: the circle tangent to both lines where the TCP leaves and rejoins them
    theta = np.pi - phi  # the angle between the two lines at the corner
    bis = (-u_in + u_out) / np.linalg.norm(-u_in + u_out)
    centre = corner + bis * expect_d / np.cos(theta / 2.0)
    leave, join = corner - expect_d * u_in, corner + expect_d * u_out
    assert np.linalg.norm(centre - leave) == pytest.approx(R[1]) == pytest.approx(np.linalg.norm(centre - join))
    assert abs(np.dot(centre - leave, u_in)) < 1e-9 and abs(np.dot(centre - join, u_out)) < 1e-9  # tangent
    # the arc between them stays within the zone around the programmed corner
    a0, a1 = leave - centre, join - centre
    w = np.linspace(0, 1, 201)[:, None]
    arc = centre + R[1] * (np.sin((1 - w) * phi) * a0 + np.sin(w * phi) * a1) / (np.sin(phi) * R[1])
    assert np.linalg.norm(arc - corner, axis=1).max() <= expect_d * (1 + 1e-9)
    # and the speed through it is held to the centripetal limit
    p = straight(pts, [500.0, 500.0], zone)
    assert p.v_out[1] <= np.sqrt(A * R[1]) * (1 + 1e-9)


def square(side=200.0, v=100.0, zone=5.0):
    c = np.array([[0, 0, 0], [side, 0, 0], [side, side, 0], [0, side, 0], [0, 0, 0]], float)
    return c, np.full(4, v), zone


def test_a_square_at_known_acceleration_takes_the_closed_form_time():
    pts, sp, r = square()
    v = sp[0]
    vc = min(v, np.sqrt(A * r))  # 90 deg corners: the arc's radius is the zone (d / tan 45)
    assert vc < v
    arc = r * np.pi / 2.0
    lengths = [200 - r + arc / 2, 200 - 2 * r + arc, 200 - 2 * r + arc, 200 - r + arc / 2]
    ends = [(0.0, vc), (vc, vc), (vc, vc), (vc, 0.0)]
    expected = sum(
        ramp_t(v - a) + ramp_t(v - b) + (L - ramp_d(a, v) - ramp_d(v, b)) / v for L, (a, b) in zip(lengths, ends)
    )
    p = straight(pts, sp, r)
    assert p.total_s == pytest.approx(expected, rel=1e-12)
    assert np.allclose(p.v_out[1:4], vc)


def test_the_screws_lag_is_scipys_ode_solution():
    rng = np.random.default_rng(7)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.4, 12))])
    flows = rng.uniform(-50, 400, 12)
    tau = 0.3
    at = np.linspace(0, times[-1] + 1.0, 97)

    def rhs(t, y):
        k = np.searchsorted(times, t, side="right") - 1
        u = flows[k] if 0 <= k < len(flows) else 0.0
        return [(u - y[0]) / tau, y[0]]

    ref = solve_ivp(rhs, (0, at[-1]), [0.0, 0.0], t_eval=at, max_step=0.002, rtol=1e-9, atol=1e-9)
    assert np.allclose(simulate_flow(times, flows, tau, at), ref.y[1], rtol=1e-5, atol=1e-4)


def test_corner_overfill_at_one_screw_speed_and_an_even_bead_when_the_screw_follows():
    pts, sp, r = square(side=400.0)
    v = sp[0]
    area = 12.0  # mm^2
    tau, edge = 0.3, 5.0
    prof = straight(pts, sp, r)
    volume = area * float(prof.length_mm.sum())
    plan = plan_screw(pts, np.r_[0.0, sp], [(1, 5, area * v, volume)], LIM, r, 0.5, 0.0, tau, 0.05, 0.01, edge)
    before, after = plan.bead_before, plan.bead_after
    # one screw speed: each of the 3 corners overfills by what the robot's slowing costs in time, at flow A v:
    # two ramps between v and vc, each T (v - vc) / (2 v) slower than cruising
    vc = np.sqrt(A * r)
    expected = 3 * area * v * 2 * ramp_t(v - vc) * (v - vc) / (2 * v)
    # the three corners, where the screw's start has settled (10 tau after) and before the stop's braking
    window = (before.s_mm > 300.0) & (before.s_mm < 1450.0)
    overfill = float(np.sum((before.ratio[window] - 1.0) * before.wanted_mm3[window]))
    assert overfill == pytest.approx(expected, rel=1e-3)
    assert before.worst > 0.05  # the classic corner bulge
    assert after.worst <= 0.05  # the steps keep the bead within +-5 % beyond the edges
    assert after.volume_mm3 == pytest.approx(volume, rel=1e-3)
