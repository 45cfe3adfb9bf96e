"""Vehicle models against the sample values of ghv-vehicle-model.md."""

import numpy as np
import pytest

from ascentguide.model.atmosphere import atmosphere_function
from ascentguide.model.vehicle import KeshmiriAero, TableAero, WangStengelAero, ghv

# (Mach, alpha deg, CL, CD), from the table in shared/reference/ghv-vehicle-model.md
SAMPLES = [
    (3.5, 0, -0.00097, 0.01925),
    (3.5, 6, 0.09596, 0.03365),
    (4.0, 3, 0.05044, 0.01969),
    (4.0, 10, 0.15583, 0.04882),
    (5.0, 6, 0.09603, 0.02276),
    (6.0, 0, 0.00167, 0.00622),
    (6.0, 6, 0.09203, 0.01886),
    (6.7, 3, 0.04502, 0.00859),
    (6.7, 10, 0.14304, 0.03572),
]


@pytest.mark.parametrize("mach, alpha_deg, cl_ref, cd_ref", SAMPLES)
def test_keshmiri_sample_values(mach, alpha_deg, cl_ref, cd_ref):
    cl, cd = KeshmiriAero().coefficients(mach, np.radians(alpha_deg))
    # The reference values are printed to 5 decimals; the criterion is 1e-4.
    assert abs(float(cl) - cl_ref) <= 1e-4
    assert abs(float(cd) - cd_ref) <= 1e-4


def test_scramjet_check_at_20_km():
    # ghv-vehicle-model.md: at 20 km, 1000 m/s, alpha 0, throttle 1:
    # rho = 0.08891, T = 1.166 MN, D = 0.30 MN.
    rho, a = (float(v) for v in atmosphere_function(20_000.0))
    mach = 1000.0 / a
    vehicle = ghv()
    thrust, _ = vehicle.thrust_isp(mach, 0.0, 1.0, rho, 1000.0)
    _, cd = vehicle.coefficients(mach, 0.0)
    drag = 0.5 * rho * 1000.0**2 * vehicle.reference_area_m2 * float(cd)
    assert abs(mach - 3.39) < 0.005
    assert abs(float(thrust) / 1.166e6 - 1) < 5e-4
    assert abs(drag / 0.30e6 - 1) < 0.02  # printed to two digits


def test_wang_stengel_closed_form():
    # Hand evaluation of the reference file's formula at M = 5, alpha = 0.1 rad.
    cl, cd = WangStengelAero().coefficients(5.0, 0.1)
    assert abs(float(cl) - 0.1 * (0.493 + 1.91 / 5)) < 1e-14
    assert abs(float(cd) - 0.0082 * (1.71 + 0.115 + 1) * (0.03 - 0.27 + 1)) < 1e-14


def test_table_reproduces_fit_off_grid(tmp_path):
    # A table sampled from the fit on a 0.25 Mach x 1 deg grid, written to CSV and read
    # back, reproduces the fit between grid points. Cubic B-splines of a quintic
    # polynomial: measured max error over 2000 random points 1.1e-7 in CL and 7.4e-6
    # in CD (the CD fit has the larger alpha^4, alpha^5 terms); asserted at 2e-5.
    fit = KeshmiriAero()
    table = TableAero.sample(fit, np.arange(3.0, 8.01, 0.25), np.arange(-1.0, 13.01, 1.0))
    table.to_csv(tmp_path / "aero.csv")
    table = TableAero.from_csv(tmp_path / "aero.csv")
    rng = np.random.default_rng(0)
    mach = rng.uniform(3.3, 7.5, 200)
    alpha = np.radians(rng.uniform(0.0, 12.0, 200))
    err_cl = err_cd = 0.0
    for m, a in zip(mach, alpha):
        cl_t, cd_t = (float(v) for v in table.coefficients(m, a))
        cl_f, cd_f = (float(v) for v in fit.coefficients(m, a))
        err_cl, err_cd = max(err_cl, abs(cl_t - cl_f)), max(err_cd, abs(cd_t - cd_f))
    assert err_cl < 2e-5 and err_cd < 2e-5


def test_table_rejects_a_ragged_grid(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("mach,alpha_deg,cl,cd\n4,0,0.1,0.01\n4,1,0.1,0.01\n5,0,0.1,0.01\n")
    with pytest.raises(ValueError, match="full Mach x alpha grid"):
        TableAero.from_csv(path)
