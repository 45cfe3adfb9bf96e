"""Lagged actuators in the truth plant: the closed-form response of a first-order lag, and its rate limit.

Source: a first-order lag u' = (c - u) / tau driven by a constant command c
has u(t) = c + (u0 - c) exp(-t / tau); with |u'| <= r it first ramps at r.
Tolerance 1e-7 rad: the plant's integrator runs at rtol 1e-10 (the states
are 0.05 to 0.2 rad here).
"""

import numpy as np
import pytest

from ascentguide.assemble import actuators, problem
from ascentguide.model.dynamics import si_from_normalised
from ascentguide.model.plant import Actuators, Plant
from ascentguide.scenario import default_scenario_text, load_scenario, parse_scenario


def _fly(lags, seconds):
    """``seconds`` of 6 deg and throttle 0.8 commanded, from 2 deg and 0.8."""
    pb = problem(load_scenario())
    plant = Plant(pb, actuators=lags)
    plant.controls = np.array([np.radians(2.0), 0.8])
    x0 = si_from_normalised(pb.vehicle, pb.x0)
    return plant.propagate(x0, 0.0, seconds, lambda _e: np.array([np.radians(6.0), 0.8]))


def test_a_first_order_lag_follows_its_closed_form():
    arc = _fly(Actuators(alpha_time_constant_s=0.2, throttle_time_constant_s=0.5), 1.0)
    expected = np.radians(6.0) + (np.radians(2.0) - np.radians(6.0)) * np.exp(-arc.t_s / 0.2)
    assert np.max(np.abs(arc.u[0] - expected)) < 1e-7
    assert np.max(np.abs(arc.u[1] - 0.8)) < 1e-12  # commanded where it is: it stays


def test_a_rate_limited_lag_ramps_first():
    rate = np.radians(10.0)  # 4 deg at 10 deg/s: 0.4 s of ramp, as the lag alone would be faster
    arc = _fly(Actuators(alpha_time_constant_s=0.05, alpha_rate_limit_rad_s=rate), 0.3)
    assert np.max(np.abs(arc.u[0] - (np.radians(2.0) + rate * arc.t_s))) < 1e-7


def test_the_plant_table_of_a_scenario_gives_its_actuators():
    text = default_scenario_text().replace("alpha_time_constant_s = 0.0", "alpha_time_constant_s = 0.1")
    lags = actuators(
        parse_scenario(text.replace("alpha_rate_limit_deg_s = 0.0", "alpha_rate_limit_deg_s = 20.0"), "x")
    )
    assert lags.alpha_time_constant_s == 0.1 and lags.alpha_rate_limit_rad_s == pytest.approx(
        np.radians(20.0)
    )
    assert actuators(load_scenario()).ideal  # the paper's: ideal
