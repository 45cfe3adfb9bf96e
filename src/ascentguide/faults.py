"""Fault injection in the closed loop: navigation, plant and guidance faults, and navigation checks.

A fault is declared in the scenario (``[[faults]]``: kind, ``time_s``,
``cycles`` and its size) and acts at the guidance cycles from ``time_s``
on. Navigation faults corrupt what the law is given; plant faults change
the truth; guidance faults make the law fail. ``docs/robustness.md`` says
what the closed loop does about each.
"""

from __future__ import annotations

import numpy as np

#: faults of the navigation, the plant and the guidance
NAVIGATION = ("navigation_dropout", "navigation_spike", "navigation_stale")
NAVIGATION += ("navigation_noise_step", "navigation_bias_step")
PLANT = ("thrust_loss", "density_shear")
GUIDANCE = ("solve_failure", "line_search_failure", "guidance_exception")

# Largest change of a navigation state between two cycles, per second and at once (noise):
# a vertical speed of 4 km/s, 100 m/s^2, 10 deg/s, 200 kg/s of fuel.
RATE_LIMITS = np.array([4000.0, 100.0, np.radians(10.0), 200.0])
JUMP_MARGINS = np.array([200.0, 10.0, np.radians(1.0), 100.0])


class GuidanceFault(RuntimeError):
    """An injected failure of the guidance computer."""


def _delta(spec):
    return np.array([spec.altitude_m, spec.velocity_mps, np.radians(spec.flight_path_deg), spec.mass_kg])


class Faults:
    """The faults of one flight. ``specs``: objects with the fields of the scenario's ``[[faults]]``."""

    def __init__(self, specs, cycle_s, seed=0):
        self.cycle_s = cycle_s
        self._rng = np.random.default_rng(seed)
        self.specs = [self._timed(spec) for spec in specs]
        self._last_reported = None
        self._fired = set()

    def _timed(self, spec):
        """The fault at its time: drawn uniformly in [time_s, time_max_s] from the flight's own stream."""
        latest = getattr(spec, "time_max_s", None)
        if latest is None or latest <= spec.time_s:
            return spec
        return spec.model_copy(update={"time_s": float(self._rng.uniform(spec.time_s, latest))})

    def _active(self, spec, t):
        return spec.time_s <= t + 1e-9 < spec.time_s + spec.cycles * self.cycle_s

    @staticmethod
    def _since(spec, t):
        """True at and after the fault's time: a step that stays."""
        return t + 1e-9 >= spec.time_s

    def _first(self, spec, t):
        """True at the first cycle at or after the fault's time (once)."""
        if id(spec) in self._fired or not self._since(spec, t):
            return False
        self._fired.add(id(spec))
        return True

    def navigation(self, t, measured, noise_std):
        """What navigation reports at ``t`` with the faults: ``measured`` is the healthy report."""
        x = np.array(measured, float)
        for spec in self.specs:
            if spec.kind == "navigation_bias_step" and self._since(spec, t):
                x = x + _delta(spec)
            elif spec.kind == "navigation_noise_step" and self._since(spec, t):
                x = x + self._rng.standard_normal(4) * np.asarray(noise_std, float) * max(spec.factor - 1, 0)
            elif spec.kind == "navigation_spike" and self._first(spec, t):
                x = x + _delta(spec)
        stale = any(s.kind == "navigation_stale" and self._active(s, t) for s in self.specs)
        if stale and self._last_reported is not None:
            x = self._last_reported.copy()
        if any(s.kind == "navigation_dropout" and self._active(s, t) for s in self.specs):
            x = np.full(4, np.nan)
        self._last_reported = x
        return x

    def navigation_bias(self, t):
        """The navigation bias the faults add at ``t`` (the bias steps in force), per state."""
        steps = [_delta(s) for s in self.specs if s.kind == "navigation_bias_step" and self._since(s, t)]
        return np.sum(steps, axis=0) if steps else np.zeros(4)

    def plant(self, t, plant, base):
        """Apply the plant faults in force at ``t`` to ``plant`` (``base``: its dispersion before them)."""
        p = np.array(base, float)
        for spec in self.specs:
            if spec.kind == "thrust_loss" and self._since(spec, t):
                p[3] *= 1 - spec.fraction
            elif spec.kind == "density_shear":
                p[5] = base[5] + spec.per_km
        plant.dispersion[:] = p

    def thrust_losses(self):
        """``(time_s, fraction)`` of each thrust loss, at its time as flown (drawn or not)."""
        return tuple((s.time_s, s.fraction) for s in self.specs if s.kind == "thrust_loss")

    def guidance(self, t, law):
        """Apply the guidance faults at ``t``: force the law's failures, or raise."""
        for spec in self.specs:
            if spec.kind in ("solve_failure", "line_search_failure") and self._first(spec, t):
                fault = "singular_system" if spec.kind == "solve_failure" else "line_search_failed"
                if hasattr(law, "inject"):
                    law.inject(fault, spec.cycles)
            elif spec.kind == "guidance_exception" and self._active(spec, t):
                raise GuidanceFault(f"injected guidance exception at t = {t:.1f} s")


def navigation_invalid(x, previous, elapsed_s):
    """Why a navigation state is not to be planned from, or '' if it is good.

    Not four finite numbers; the same state bit for bit as the last good one
    (stale); or a jump from it beyond what the vehicle can do in ``elapsed_s``.
    """
    x = np.asarray(x, float)
    if x.shape != (4,) or not np.all(np.isfinite(x)):
        return "navigation state not four finite numbers"
    if previous is None:
        return ""
    if np.array_equal(x, previous):
        return "navigation state stale (repeated)"
    jump = np.abs(x - previous) > RATE_LIMITS * elapsed_s + JUMP_MARGINS
    if jump.any():
        names = np.array(["altitude", "speed", "flight-path angle", "mass"])[jump]
        return "navigation jump beyond a physical rate: " + ", ".join(names)
    return ""
