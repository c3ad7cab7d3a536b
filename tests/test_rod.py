"""The Cosserat rod solver against analytic solutions (no motors, tendons force-controlled)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.rig._shooting import Shooter
from pipeline.rig.rod import RodModel, TendonRoute
from pipeline.rig.statics import Drive, solve_statics
from tests.reference_rod import reference_tip

# horizontal cantilever: tangent +x, d1 = +z (up), d2 = d3 × d1 = -y
HORIZONTAL = np.stack([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]], axis=1)


def _rod(**kw) -> RodModel:
    base = dict(
        length=1.0,
        radius=0.01,
        young=[1e9],
        shear=[1e9 / 3],
        density=0.0,
        gravity=[0.0, 0.0, -9.81],
        base_position=np.zeros(3),
        base_rotation=np.eye(3),
        tendons=(),
    )
    base.update(kw)
    return RodModel(**base)


def _finger_rod(e: float, tendon: TendonRoute, segments: int = 1) -> RodModel:
    """A 100 mm, 15 mm thick weightless silicone rod with one tendon."""
    young = [e * (k + 1) for k in range(segments)]
    return _rod(
        length=0.1, radius=0.0075, young=young, shear=[y / 3 for y in young], tendons=(tendon,)
    )


def _turning_rate(shooter: Shooter, rotations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mid-step arc lengths and the tangent's turning rate in the d1-d3 plane [rad/m]."""
    angle = np.unwrap(np.arctan2(rotations[:, 0, 2], rotations[:, 2, 2]))
    return 0.5 * (shooter.nodes[1:] + shooter.nodes[:-1]), np.diff(angle) / np.diff(shooter.nodes)


def test_pure_tendon_moment_gives_constant_curvature():
    """One straight force-controlled tendon bends the rod at constant κ = τ r / (E I)."""
    e, r, tau = 0.8e6, 0.005, 1.5
    rod = _finger_rod(e, TendonRoute([r, 0.0], 0.1))
    sh = Shooter(rod, 24)
    sol = solve_statics(sh, Drive(tension=[tau]))
    kappa = tau * r / (e * rod.second_moment)
    _, rate = _turning_rate(sh, sol.rotations)  # per unit reference arc length
    assert np.allclose(rate, kappa, rtol=5e-3)
    assert np.ptp(rate) < 1e-6 * kappa  # constant along the rod
    # the centreline is a circle of radius v3 / κ, v3 = 1 - τ / EA (the tendon also compresses)
    v3 = 1.0 - tau / (e * rod.area)
    centre = np.array([v3 / kappa, 0.0, 0.0])
    assert np.allclose(np.linalg.norm(sol.positions - centre, axis=1), v3 / kappa, rtol=1e-6)


def test_self_weight_cantilever_matches_beam_theory():
    """A horizontal cantilever under its own weight sags q L⁴ / (8 E I) at the tip."""
    e, rho = 2e11, 7800.0
    rod = _rod(young=[e], shear=[e / 3], density=rho, base_rotation=HORIZONTAL)
    sol = solve_statics(Shooter(rod, 24), Drive(tension=[]))
    q = rho * rod.area * 9.81
    expected = q * rod.length**4 / (8 * e * rod.second_moment)
    assert expected / rod.length < 1e-2  # small deflection
    assert -sol.positions[-1, 2] == pytest.approx(expected, rel=1e-2)


def test_large_deflection_tip_load_matches_elastica():
    """A tip load with P L² / (E I) = 1 moves the tip to 0.3017 L across and 0.9436 L along."""
    rod = _rod(base_rotation=HORIZONTAL)
    load = 1e9 * rod.second_moment / rod.length**2
    rod = _rod(base_rotation=HORIZONTAL, tip_force=[0.0, 0.0, -load])
    sol = solve_statics(Shooter(rod, 24), Drive(tension=[]))
    tip = sol.positions[-1] / rod.length
    assert -tip[2] == pytest.approx(0.3017, rel=1e-2)
    assert tip[0] == pytest.approx(0.9436, rel=1e-2)


def test_tendons_ending_early_bend_only_the_part_they_span():
    """A tendon anchored at mid-length curves the proximal half and leaves the distal half straight."""
    e, r, tau = 0.8e6, 0.005, 1.0
    rod = _finger_rod(e, TendonRoute([r, 0.0], 0.05))
    sh = Shooter(rod, 24)
    sol = solve_statics(sh, Drive(tension=[tau]))
    mid, rate = _turning_rate(sh, sol.rotations)
    assert np.allclose(rate[mid < 0.05], tau * r / (e * rod.second_moment), rtol=5e-3)
    assert np.allclose(rate[mid > 0.05], 0.0, atol=1e-9)


def test_stiffness_segments_keep_the_moment_continuous():
    """A uniform tendon moment curves a two-segment rod at κ ∝ 1/E in each segment."""
    e, r, tau = 0.8e6, 0.005, 1.0
    rod = _finger_rod(e, TendonRoute([r, 0.0], 0.1), segments=2)
    sh = Shooter(rod, 24)
    sol = solve_statics(sh, Drive(tension=[tau]))
    mid, rate = _turning_rate(sh, sol.rotations)
    kappa = tau * r / (e * rod.second_moment)
    assert np.allclose(rate[mid < 0.05], kappa, rtol=5e-3)
    assert np.allclose(rate[mid > 0.05], kappa / 2, rtol=5e-3)


def _general_rod() -> RodModel:
    """A hanging finger with a helical tendon, a short straight one, two stiffness segments and rest curvature."""
    e = 0.5e6
    return _rod(
        length=0.1,
        radius=0.0075,
        young=[e, 1.2 * e],
        shear=[e / 3, 1.2 * e / 3],
        density=1100.0,
        base_position=[0.0, 0.0, 0.3],
        base_rotation=np.diag([1.0, -1.0, -1.0]),
        rest_curvature=[0.4, -0.3, 0.0],
        tendons=(
            TendonRoute([0.005, 0.0], 0.1, twist=np.pi / 0.1),
            TendonRoute([-0.004, 0.002], 0.06),
        ),
    )


def test_compiled_kernel_matches_numpy_shooter():
    """The compiled integrator and the numpy reference integrator agree to round-off."""
    sh = Shooter(_general_rod(), 24)
    rng = np.random.default_rng(0)
    vu0 = sh.wstar + rng.normal(0, [0.01, 0.01, 0.01, 5.0, 5.0, 1.0], (5, 6))
    tau = rng.uniform(0, 3, (5, 2))
    fast, ref = sh.run(vu0, tau, keep=True), sh.run_numpy(vu0, tau, keep=True)
    assert np.allclose(fast.tip_load, ref.tip_load, rtol=1e-10, atol=1e-10)
    assert np.allclose(fast.positions, ref.positions, atol=1e-13)
    assert np.allclose(fast.rotations, ref.rotations, atol=1e-12)
    assert np.allclose(fast.path_lengths, ref.path_lengths, atol=1e-14)


def test_shooting_matches_independent_total_load_solver():
    """Helical routing, an early anchor, segments, rest curvature and gravity match scipy's solve."""
    rod = _general_rod()
    tau = np.array([1.5, 0.8])
    sol = solve_statics(Shooter(rod, 24), Drive(tension=tau))
    # the reference starts from the rod's weight alone, not from our solution
    guess = np.concatenate([-rod.weight_per_length() * rod.length, np.zeros(3)])
    tip, frame = reference_tip(rod, tau, guess)
    assert np.linalg.norm(sol.positions[-1] - tip) < 1e-6
    assert np.allclose(sol.rotations[-1], frame, atol=1e-5)
    assert np.linalg.norm(tip - rod.base_position - [0, 0, -rod.length]) > 0.01  # it did bend
