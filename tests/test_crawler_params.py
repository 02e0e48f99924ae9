"""Typed parameters: derived quantities and input checks."""

import math

import pytest

from crawler.robot.params import LatticeParams, PadParams, RobotParams, SceneParams


def test_lattice_derived_quantities_at_scale_2_5():
    lattice = LatticeParams()
    assert lattice.length == pytest.approx(0.1255)
    assert lattice.hole_radius == pytest.approx(0.01365)
    assert lattice.energy_scale == pytest.approx(24e3 * 0.1255**2 * 0.1)
    porosity = 12 * math.pi * 5.46**2 / 50.2**2
    assert lattice.solid_fraction == pytest.approx(1.0 - porosity)
    assert lattice.mass == pytest.approx(1070.0 * (1.0 - porosity) * 0.1255**2 * 0.1)
    assert lattice.compressed_height == pytest.approx(0.1255 * 0.94)


def test_lattice_dynamics_defaults_trace_to_the_fe_modal_asset():
    """Masses on the lattice coordinates are the shipped FE study's (assets/fe/modes/modes.json),
    scaled with the lattice, and so are density and loss factor; explicit values still win."""
    import json

    from crawler.robot.params import MODES_ASSET

    record = json.loads(MODES_ASSET.read_text())
    for design in ("robot", "baseline"):
        sim = record["designs"][design]["sim_parameters"]
        for depth in (0.1, 0.05):
            lattice = LatticeParams(dynamics_design=design, depth=depth)
            assert lattice.density == record["elastomer"]["density_kg_m3"] == 1070.0
            assert lattice.loss_factor == record["elastomer"]["loss_factor"]
            # shear and opening: the loss model's state-dependent damping (crawler.robot.coupling)
            assert lattice.shear_damping is None and lattice.delta_damping is None
            unit = lattice.loss_factor * math.sqrt(lattice.shear_modulus * lattice.density) * lattice.length * depth
            assert lattice.compression_damping == pytest.approx(sim["damping_bar"]["compression"] * unit, rel=1e-12)
            assert lattice.delta_mass == pytest.approx(sim["mass_fractions"]["delta"] * lattice.mass, rel=1e-12)
            assert lattice.top_mass == pytest.approx(sim["mass_fractions"]["top_share"] * lattice.mass, rel=1e-12)
            assert lattice.bottom_mass == pytest.approx(sim["mass_fractions"]["bottom_share"] * lattice.mass, rel=1e-12)
        # the FE study's lattice mass at the defaults is the params' (same density; the robot design's
        # nudged holes have 0.1 % less elastomer than the circular ones of the formula)
        assert LatticeParams(dynamics_design=design).mass == pytest.approx(sim["lattice_mass_kg_at_default"], rel=2e-3)
    assert LatticeParams(shear_damping=3.0).shear_damping == 3.0
    robot = RobotParams()
    assert robot.fixture_body_mass == pytest.approx(0.2 + 0.1 + robot.lattice.bottom_mass)
    assert robot.top_body_mass == pytest.approx(0.2 + robot.lattice.top_mass)
    with pytest.raises(ValueError, match="no FE dynamics"):
        LatticeParams(dynamics_design="other")


@pytest.mark.parametrize(
    "build, message",
    [
        (lambda: LatticeParams(depth=-0.1), "depth"),
        (lambda: LatticeParams(compression=0.6), "compression"),
        (lambda: LatticeParams(shear_modulus=float("nan")), "shear_modulus"),
        (lambda: PadParams(lift_force=0.1), "weight"),
        (lambda: PadParams(stiffness=100.0), "press_force"),
        (lambda: SceneParams(gait="walk"), "gait"),
        (lambda: SceneParams(integrator="implicit"), "integrator"),
        (lambda: SceneParams(contact_damping_ratio=0.0), "contact_damping_ratio"),
        (lambda: SceneParams(solver_iterations=0), "solver_iterations"),
        (lambda: SceneParams(solver_iterations=2.5), "solver_iterations"),
        (lambda: SceneParams(noslip_iterations=-1), "noslip_iterations"),
        (lambda: SceneParams(solver_tolerance=float("nan")), "solver_tolerance"),
        (lambda: SceneParams(contact_time_constant=float("inf")), "contact_time_constant"),
        (lambda: SceneParams(timestep=3e-3), "contact_time_constant"),
        (lambda: SceneParams(timestep=4e-3, contact_time_constant=1e-2), "pad bellows"),
        (lambda: RobotParams(lattice=LatticeParams(compression=0.2)), "compression drive"),
    ],
)
def test_bad_parameters_raise_clear_errors(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_the_time_step_check_says_which_constant_to_change_and_to_what():
    with pytest.raises(ValueError, match=r"timestep 0\.003 s needs contact_time_constant >= 0\.006 s .*pass "
                                         r"contact_time_constant=0\.006"):
        SceneParams(timestep=3e-3, contact_time_constant=2e-3)
    with pytest.raises(ValueError, match=r"need timestep < 0\.002242 s, or CompressionParams\.stiffness < 6\.\d+e\+05 N/m"):
        SceneParams(gait="global", timestep=2.5e-3, contact_time_constant=5e-3, integrator="implicitfast")
    with pytest.raises(ValueError, match=r"pad bellows .* need timestep < 0\.002472 s.*integrator='implicitfast'"):
        SceneParams(timestep=2.5e-3, contact_time_constant=5e-3)
    assert SceneParams(timestep=2.5e-3, contact_time_constant=5e-3, integrator="implicitfast").timestep == 2.5e-3
    assert SceneParams(gait="global").timestep == 2e-3  # the default step suits the compression servo


def test_the_stability_limits_are_those_of_mujocos_step():
    """largest_stable_step against the spectral radius of the semi-implicit Euler step matrix."""
    import numpy as np

    from crawler.robot.params import largest_stable_step

    def radius(h, a, g, implicit):
        if implicit:  # v+ = (v - h a x) / (1 + h g), x+ = x + h v+
            step = np.array([[1.0 - h * h * a / (1 + h * g), h / (1 + h * g)], [-h * a / (1 + h * g), 1 / (1 + h * g)]])
        else:  # v+ = v - h (a x + g v)
            step = np.array([[1.0 - h * h * a, h * (1.0 - h * g)], [-h * a, 1.0 - h * g]])
        return max(abs(np.linalg.eigvals(step)))

    for k, c, m in ((5e3, 10.0, 0.02), (8e5, 190.0, 0.79), (2e4, 5.0, 0.058)):
        for implicit in (False, True):
            h = largest_stable_step(k, c, m, implicit)
            assert radius(0.999 * h, k / m, c / m, implicit) < 1.0 < radius(1.001 * h, k / m, c / m, implicit)


def test_the_solver_constants_reach_the_compiled_model():
    import mujoco

    from crawler.robot.mjcf import HomePose, scene_mjcf

    params = SceneParams(timestep=5e-4, integrator="RK4", contact_time_constant=3e-3, contact_damping_ratio=0.7,
                         contact_impedance=0.95, friction_impedance_ratio=50.0, solver_iterations=17,
                         solver_tolerance=1e-6, noslip_iterations=3)
    model = mujoco.MjModel.from_xml_string(*scene_mjcf(params, HomePose(0.0, 0.0), 1))
    opt = model.opt
    assert (opt.timestep, opt.integrator, opt.impratio) == (5e-4, mujoco.mjtIntegrator.mjINT_RK4, 50.0)
    assert (opt.iterations, opt.tolerance, opt.noslip_iterations) == (17, 1e-6, 3)
    assert model.npair == 2
    for k in range(model.npair):
        assert model.pair_solref[k].tolist() == [3e-3, 0.7]
        assert model.pair_solimp[k][:2].tolist() == [0.95, 0.95]
