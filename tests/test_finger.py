"""The virtual finger: motors, slack, symmetry, markers, determinism and the reality gap."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.errors import ConfigError, MotorLimitError, NonConvergenceError
from pipeline.rig.finger import VirtualFinger, load_finger
from pipeline.rig.spec import SolverSettings


@pytest.fixture(scope="module")
def params(params_file):
    return load_params(params_file)


@pytest.fixture(scope="module")
def nominal(params):
    return load_finger(Params.of(params).rig, nominal=True)


def _bend_deg(state) -> float:
    """Angle of the tip tangent from straight down, signed by the x direction it leans to."""
    d3 = state.tip_rotation[:, 2]
    return float(np.degrees(np.arctan2(d3[0], -d3[2])))


def test_mirrored_commands_give_mirrored_shapes(nominal):
    """Swapping the two motor commands mirrors the nominal finger's shape in x."""
    for a, b in [(400, -200), (700, 0), (250, 900)]:
        left, right = nominal.solve([a, b]), nominal.solve([b, a])
        mirror = np.array([-1.0, 1.0, 1.0])
        assert np.allclose(left.positions, right.positions * mirror, atol=1e-9)
        assert np.allclose(left.marker_centers(), right.marker_centers() * mirror, atol=1e-9)
        assert np.allclose(left.tensions, right.tensions[::-1], rtol=1e-7, atol=1e-9)


def test_slack_tendon_has_zero_tension_and_no_effect(nominal):
    """Paying a tendon out past slack gives it zero tension and leaves the shape as it was."""
    slack_a, slack_b = nominal.solve([500, -300]), nominal.solve([500, -900])
    assert slack_a.tensions[1] == 0.0 and slack_b.tensions[1] == 0.0
    assert slack_a.tensions[0] > 1.0
    assert np.allclose(slack_a.positions, slack_b.positions, atol=1e-9)
    assert slack_a.tensions[0] == pytest.approx(slack_b.tensions[0], rel=1e-8)
    held = nominal.solve([500, 0])  # the held antagonist is stretched by the bend and resists it
    assert held.tensions[1] > 0.1 and abs(_bend_deg(held)) < abs(_bend_deg(slack_a))


def test_full_motor_range_bends_past_45_degrees_both_ways(nominal, params):
    """The motor limits bend the finger well past 45° to either side."""
    lo, hi = params["rig"]["motors"]["min_steps"], params["rig"]["motors"]["max_steps"]
    assert _bend_deg(nominal.solve([hi[0], lo[1]])) > 90.0
    assert _bend_deg(nominal.solve([lo[0], hi[1]])) < -90.0


def test_gravity_visibly_shapes_the_bent_finger(params):
    """The same command bends a weightless finger differently by several millimetres."""
    heavy = load_finger(Params.of(params).rig, nominal=True)
    light = VirtualFinger(heavy.spec.with_(gravity=0.0), heavy.solver)
    a = [800, -800]
    gap = np.linalg.norm(heavy.solve(a).tip_position - light.solve(a).tip_position)
    assert gap > 4e-3


def test_rest_pose_hangs_down_with_markers_facing_minus_y(nominal, params):
    """With both tendons slack the finger hangs from the ceiling: d3 = -z, d1 = +x, d2 = -y."""
    state = nominal.solve([-1000, -1000])
    ceiling = params["rig"]["cube"]["side"]
    assert np.allclose(state.positions[0], [0.0, 0.0, ceiling])
    assert np.allclose(state.rotations[0], [[1, 0, 0], [0, -1, 0], [0, 0, -1]], atol=1e-12)
    assert np.allclose(state.tip_rotation, [[1, 0, 0], [0, -1, 0], [0, 0, -1]], atol=1e-9)
    assert np.all(state.tensions == 0.0)
    for m in state.markers:
        assert np.allclose(m.normal, [0, -1, 0], atol=1e-9) and np.allclose(
            m.x_axis, [1, 0, 0], atol=1e-9
        )
        assert m.center[1] < -nominal.spec.radius  # on a tab outside the surface


def test_markers_keep_facing_minus_y_while_bending(nominal):
    """Bending in the x-z plane turns the markers about y only, so they keep facing -y."""
    state = nominal.solve([900, -400])
    ids = [m.id for m in state.markers]
    assert ids == sorted(ids) == list(range(6))
    for m in state.markers:
        assert np.allclose(m.normal, [0, -1, 0], atol=1e-9)
        assert abs(np.linalg.norm(m.x_axis) - 1) < 1e-12 and abs(m.normal @ m.x_axis) < 1e-12
    centres = state.marker_centers()
    assert np.all(np.diff(centres[:, 0]) > 0)  # spread along the bent finger, base to tip


def test_a_marker_on_another_face_faces_along_its_angle(params):
    """A marker at face angle f faces cos f d1 + sin f d2, stands radius + standoff out, and
    face 90 is the default +d2 placement."""
    faces = [90.0, 0.0, 210.0, 330.0, 180.0, 45.0]
    markers = {**params["rig"]["markers"], "faces": faces}
    finger = load_finger(
        Params.of({**params, "rig": {**params["rig"], "markers": markers}}).rig, nominal=True
    )
    state = finger.solve([300, -200])
    k = {float(s): i for i, s in enumerate(state.s)}
    spec = finger.spec
    for m, face, station in zip(state.markers, faces, spec.markers.stations, strict=True):
        frame = state.rotations[k[station]]
        c, s = np.cos(np.radians(face)), np.sin(np.radians(face))
        normal = c * frame[:, 0] + s * frame[:, 1]
        assert np.allclose(m.normal, normal, atol=1e-12)
        assert np.allclose(m.x_axis, s * frame[:, 0] - c * frame[:, 1], atol=1e-12)
        out = (m.center - state.positions[k[station]]) @ normal
        assert out == pytest.approx(spec.radius + spec.markers.standoff, abs=1e-12)
    default = load_finger(Params.of(params).rig, nominal=True).solve([300, -200]).markers[0]
    assert np.array_equal(default.normal, state.markers[0].normal)
    assert np.array_equal(default.center, state.markers[0].center)


def test_same_seed_and_alpha_give_identical_results(params):
    """Two fingers of the same seed agree bit for bit, whatever else they solved before."""
    a, b = load_finger(Params.of(params).rig, seed=3), load_finger(Params.of(params).rig, seed=3)
    b.solve([-400, 800])
    b.solve([1000, 1000])
    for alpha in ([350, -120], [0, 0]):
        sa, sb = a.solve(alpha), b.solve(alpha)
        assert np.array_equal(sa.positions, sb.positions) and np.array_equal(
            sa.tensions, sb.tensions
        )
        assert np.array_equal(sa.marker_centers(), sb.marker_centers())


def test_perturbed_instance_differs_from_nominal(params, nominal):
    """The reality gap moves the markers by a fraction of a millimetre or more."""
    actual = load_finger(Params.of(params).rig)
    alpha = [600, -200]
    shift = np.linalg.norm(
        actual.solve(alpha).marker_centers() - nominal.solve(alpha).marker_centers(), axis=1
    )
    assert shift.max() > 2e-4
    truth = actual.ground_truth
    assert truth.seed == params["rig"]["instance"]["seed"]
    assert not np.array_equal(truth.actual.young, truth.nominal.young)
    assert (
        np.max(np.abs(truth.actual.young / truth.nominal.young - 1))
        <= params["rig"]["instance"]["stiffness_spread"]
    )
    other = load_finger(Params.of(params).rig, seed=truth.seed + 1)
    assert not np.array_equal(other.ground_truth.actual.tendon_offsets, truth.actual.tendon_offsets)


def test_bad_commands_raise_named_errors(nominal):
    """Out-of-limit, wrong-length and fractional commands raise before anything is solved."""
    with pytest.raises(MotorLimitError, match="outside its limits"):
        nominal.solve([1001, 0])
    with pytest.raises(ConfigError, match="needs 2 motor positions"):
        nominal.solve([1, 2, 3])
    with pytest.raises(ConfigError, match="whole steps"):
        nominal.solve([1.5, 0])


def test_non_convergence_carries_alpha_and_residual(nominal):
    """A solver that cannot converge raises NonConvergenceError with the command and residual."""
    starved = VirtualFinger(nominal.spec, SolverSettings(max_iter=1, tol=1e-30))
    with pytest.raises(NonConvergenceError) as info:
        starved.solve([200, 0])
    assert info.value.alpha is not None and np.isfinite(info.value.residual)


def test_state_fills_every_field(nominal):
    """A solved state has consistent stations, frames, radius, tensions and a tiny residual."""
    state = nominal.solve([300, 0])
    k = state.s.size
    assert (
        state.positions.shape == (k, 3)
        and state.rotations.shape == (k, 3, 3)
        and state.radius.shape == (k,)
    )
    assert np.allclose(state.rotations.transpose(0, 2, 1) @ state.rotations, np.eye(3), atol=1e-12)
    assert state.residual < 1e-9 and state.iterations >= 0
    assert state.alpha.tolist() == [300, 0]


def test_mount_pose_is_configurable(params):
    """A finger mounted horizontally on a wall sags under its own weight with both tendons slack."""
    side = {**params, "rig": {**params["rig"], "finger": {**params["rig"]["finger"]}}}
    side["rig"]["finger"].update(
        mount_position=[-0.15, 0.0, 0.15], mount_d3=[1.0, 0.0, 0.0], mount_d1=[0.0, 0.0, 1.0]
    )
    state = load_finger(Params.of(side).rig, nominal=True).solve([-1000, -1000])
    assert np.allclose(state.positions[0], [-0.15, 0.0, 0.15])
    assert state.tip_position[0] > -0.15 + 0.05  # it points along +x
    assert state.tip_position[2] < 0.15 - 0.01  # and droops under gravity


@pytest.mark.parametrize(
    ("table", "key", "value", "message"),
    [
        ("finger", "mount_d1", [0.0, 0.0, 1.0], "perpendicular"),
        ("tendons", "offsets", [[0.009, 0.0], [-0.005, 0.0]], "inside the finger"),
        ("motors", "max_steps", [-2000, 1000], "min < max"),
        ("markers", "ids", [0, 1, 2, 3, 4, 4], "distinct"),
        ("markers", "faces", [90.0, 90.0], "one finite angle"),
        ("finger", "young", "soft", "malformed"),
    ],
)
def test_bad_rig_parameters_raise_config_error(params, table, key, value, message):
    """A malformed [rig.*] value is a ConfigError that names the problem."""
    bad = {**params, "rig": {**params["rig"], table: {**params["rig"][table], key: value}}}
    with pytest.raises(ConfigError, match=message):
        load_finger(Params.of(bad).rig)


@pytest.mark.parametrize("alpha", [(0, 0), (700, -300), (1000, 1000), (-200, 900)])
def test_mount_carries_the_weight_whatever_the_command(params, alpha):
    """Tendons are internal: the base load is the finger's weight and its moment about the base."""
    finger = load_finger(Params.of(params).rig, seed=5)
    state = finger.solve(alpha)
    load = finger.mount_load(alpha)
    spec = finger.spec
    q = spec.density * np.pi * spec.radius**2 * spec.gravity  # weight per length [N/m]
    # to the integrator's accuracy, tiny next to tensions of up to ~8 N
    assert np.allclose(load[:3], [0.0, 0.0, -q * spec.length], atol=1e-6)
    # moment of the weight about the base, trapezoid rule over the nodes
    arm = state.positions - state.positions[0]
    weight = np.cross(arm, [0.0, 0.0, -q])
    expected = np.sum(0.5 * (weight[1:] + weight[:-1]) * np.diff(state.s)[:, None], axis=0)
    assert np.allclose(load[3:], expected, atol=2e-3 * q * spec.length**2)
