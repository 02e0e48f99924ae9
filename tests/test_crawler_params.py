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
    assert lattice.mass == pytest.approx(1100.0 * (1.0 - porosity) * 0.1255**2 * 0.1)
    assert lattice.compressed_height == pytest.approx(0.1255 * 0.94)


@pytest.mark.parametrize(
    "build, message",
    [
        (lambda: LatticeParams(depth=-0.1), "depth"),
        (lambda: LatticeParams(compression=0.6), "compression"),
        (lambda: LatticeParams(shear_modulus=float("nan")), "shear_modulus"),
        (lambda: PadParams(lift_force=0.1), "weight"),
        (lambda: PadParams(stiffness=100.0), "press_force"),
        (lambda: SceneParams(gait="walk"), "gait"),
        (lambda: SceneParams(integrator="RK4"), "integrator"),
        (lambda: SceneParams(timestep=2e-3), "contact_time_constant"),
        (lambda: SceneParams(timestep=4e-3, contact_time_constant=1e-2), "pad bellows"),
        (lambda: RobotParams(lattice=LatticeParams(compression=0.2)), "compression drive"),
    ],
)
def test_bad_parameters_raise_clear_errors(build, message):
    with pytest.raises(ValueError, match=message):
        build()
