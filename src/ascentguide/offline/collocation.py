"""The off-line fuel-optimal reference trajectory, by direct collocation.

Two transcriptions of the same :class:`~ascentguide.problem.AscentProblem`,
both Hermite-Simpson (separated form) and solved by IPOPT:

* :func:`solve_energy_domain` - the paper's form, E from E0 to E_f, giving
  the reference trajectory with costate estimates from the NLP multipliers;
* :func:`solve_time_domain` - eq. (1) in SI with free final time: the
  robust one (no division by dE/dtau), solved from a cold start built from
  the boundary conditions alone; it seeds the energy domain, and it is an
  independent cross-check of the fuel.

Both carry the same path constraints: q <= q_max and dE/dtau >= the floor
:data:`~ascentguide.model.problem.MIN_ENERGY_RATE`, below which energy is no
valid independent variable (a time-domain optimum may otherwise overshoot
E_f and coast back to it, which no energy-domain trajectory can follow).

Every optimum can be re-integrated explicitly by
:func:`ascentguide.plant.reintegrate`.

The route of :func:`solve_energy_domain`, each step only if the ones before
failed (``docs/missions.md`` has the measurements that chose it):

1. with a ``guess``, a plain warm start from it, then proximal solves
   from it (:meth:`EnergyDomainNLP.proximal_solver`);
2. without one, the energy domain's own cold start (:func:`_cold_start`)
   on ``COARSE_INTERVALS`` intervals, each mesh seeding one twice as fine;
3. the time-domain problem solved cold and refined on this mesh
   (:func:`time_domain_seed`), and the energy domain walked from it by
   proximal solves (IPOPT's monotone barrier, then its adaptive one);
4. step 3 on a mesh ``FINER_MESH_FACTOR`` times finer (capped at 400): on
   coarse meshes uniform in energy some missions' NLPs have no optimum
   IPOPT reaches, while the finer one solves.

Steps 1 and 2 are the route this project had before; where they solve
(the paper's mission and its cases among them) the optimum is theirs.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..model.constants import EARTH_RADIUS_M, VELOCITY_UNIT_MPS
from ..model.dynamics import energy, normalised_from_si, si_from_normalised
from ..model.problem import MIN_ENERGY_RATE, U_SCALE, X_LOWER, X_OFFSET, X_SCALE, X_UPPER
from ..model.trajectory import (
    Trajectory,
    interleave,
    mapped,
    simpson,
    time_along_energy,
    time_from_energy_rate,
)

DEFAULT_INTERVALS = 40
_FUEL_SCALE = X_SCALE[3]  # cost unit: ~5.5 t of fuel in mu


SEED_INTERVALS = 20  # mesh of the cold time-domain solve that seeds finer meshes
MAX_ITERATIONS = 500
TOLERANCE = 1e-10


def ipopt_options(print_level=0, max_iterations=MAX_ITERATIONS, tolerance=TOLERANCE, **extra):
    """CasADi options of an IPOPT solve: tight tolerances, ``extra`` as IPOPT option names."""
    opts = {
        "ipopt.print_level": print_level,
        "print_time": False,
        "ipopt.tol": tolerance,
        "ipopt.acceptable_tol": 100 * tolerance,
        "ipopt.max_iter": max_iterations,
        "ipopt.sb": "yes",
    }
    opts.update({f"ipopt.{k}": v for k, v in extra.items()})
    return opts


#: IPOPT options of a warm start: a small initial barrier keeps the guess's active bounds
WARM_START_OPTIONS = {"mu_init": 1e-5, "bound_push": 1e-6, "bound_frac": 1e-6}


@dataclass
class OptimalSolution:
    """Result of an off-line solve, in the spirit of ``scipy.optimize.OptimizeResult``."""

    trajectory: Trajectory
    fuel_kg: float
    final_time_s: float
    solve_time_s: float
    iterations: int
    success: bool
    status: str
    intervals: int
    extra: dict = field(default_factory=dict)


class _HermiteSimpson:
    """Separated Hermite-Simpson collocation of ``dz/ds = F(z, w, theta)`` on s in [0, 1].

    Decision vector: node states and controls, midpoint states and controls,
    and the free parameters ``theta``. ``G`` is the running cost on s.
    """

    def __init__(self, F, G, n_intervals, nx, nu, ntheta=0):
        n = n_intervals
        self.n, self.nx, self.nu = n, nx, nu
        z = ca.MX.sym("z", nx, n + 1)
        w = ca.MX.sym("w", nu, n + 1)
        zm = ca.MX.sym("zm", nx, n)
        wm = ca.MX.sym("wm", nu, n)
        theta = ca.MX.sym("theta", ntheta)
        h = 1.0 / n
        th_n = ca.repmat(theta, 1, n + 1)
        th_m = ca.repmat(theta, 1, n)
        Fn = F.map(n + 1)(z, w, th_n)
        Fm = F.map(n)(zm, wm, th_m)
        Gn = G.map(n + 1)(z, w, th_n)
        Gm = G.map(n)(zm, wm, th_m)
        integral = z[:, 1:] - z[:, :-1] - simpson(h, Fn[:, :-1], Fm, Fn[:, 1:])
        hermite = zm - 0.5 * (z[:, :-1] + z[:, 1:]) - h / 8 * (Fn[:, :-1] - Fn[:, 1:])
        self.cost = ca.sum2(simpson(h, Gn[:, :-1], Gm, Gn[:, 1:]))
        self.defects = ca.vertcat(ca.vec(integral), ca.vec(hermite))
        self.z, self.w, self.zm, self.wm, self.theta = z, w, zm, wm, theta
        self.vars = ca.vertcat(ca.vec(z), ca.vec(w), ca.vec(zm), ca.vec(wm), theta)
        self.n_simpson = integral.numel()

    def pack(self, z, w, zm, wm, theta=()):
        return np.concatenate(
            [np.ravel(z, "F"), np.ravel(w, "F"), np.ravel(zm, "F"), np.ravel(wm, "F"), np.ravel(theta)]
        )

    def unpack(self, vector):
        vector = np.asarray(vector).ravel()
        n, nx, nu = self.n, self.nx, self.nu
        sizes = [nx * (n + 1), nu * (n + 1), nx * n, nu * n]
        parts = np.split(vector, np.cumsum(sizes))
        return (
            parts[0].reshape(nx, n + 1, order="F"),
            parts[1].reshape(nu, n + 1, order="F"),
            parts[2].reshape(nx, n, order="F"),
            parts[3].reshape(nu, n, order="F"),
            parts[4],
        )


def _cold_start(problem, n):
    """The cold start on the ``2 n + 1`` points of the energy mesh: its grid, state and control."""
    grid_e = problem.e0 + (problem.ef - problem.e0) * np.linspace(0, 1, 2 * n + 1)
    s = (grid_e - problem.e0) / (problem.ef - problem.e0)
    radius = problem.x0[0] + s * (problem.target_radius - problem.x0[0])
    speed = np.sqrt(2 * (grid_e + 1 / radius))
    gamma = (
        np.radians(problem.initial_flight_path_deg) * (1 - s)
        + np.radians(problem.target_flight_path_deg) * s
        + np.radians(2.0) * np.sin(np.pi * s)
    )
    mu = problem.x0[3] - 0.05 * s
    x = np.vstack([radius, speed, gamma, mu])
    u = np.vstack([np.full_like(s, np.radians(3.0)), np.full_like(s, 0.9)])
    return grid_e, x, u


def _cold_guess(problem, n):
    """A cold start from the boundary conditions alone, on ``2 n + 1`` points.

    Altitude linear in energy from the initial to the target state, a gentle
    flight-path bump, 5 % of the mass burned, alpha 3 deg and throttle 0.9;
    the time along it is that of the vehicle's own energy rate on this path
    (floored at a tenth of its largest value where the guess decelerates).
    """
    grid_e, x, u = _cold_start(problem, n)
    rate = np.asarray(mapped(problem.energy_rate, len(grid_e))(x, u, problem.dispersion)).ravel()
    rate = np.maximum(rate, 0.1 * max(rate.max(), MIN_ENERGY_RATE))
    return Trajectory(
        energy=grid_e,
        state=x.T,
        control=u.T,
        time_s=time_from_energy_rate(grid_e, rate),
        mass_ref_kg=problem.vehicle.initial_mass_kg,
        midpoints=True,
    )


#: the energy-domain NLPs built in this process, by problem (or vehicle) and mesh (at most ``_NLPS_KEPT``)
_NLPS, _NLPS_KEPT = {}, 16


def energy_domain_nlp(problem, intervals, search=False):
    """The :class:`EnergyDomainNLP` of ``problem`` on ``intervals``, built once per process.

    ``search``: the vehicle's one NLP for every case (:class:`EnergyDomainNLP`'s ``search``),
    which serves every seed of a hindsight search and every flight's optimum on equal terms.
    Otherwise the problem's own, which serves its solves from many seeds. Built afresh for a
    problem without a vehicle key.
    """
    if problem.vehicle_key is None:
        return EnergyDomainNLP(problem, intervals, search)
    if search:
        key = (problem.vehicle_key, intervals, "search")
    else:
        key = (problem.signature(), tuple(float(v) for v in problem.dispersion), intervals)
    if key not in _NLPS:
        if len(_NLPS) >= _NLPS_KEPT:
            _NLPS.pop(next(iter(_NLPS)))
        _NLPS[key] = EnergyDomainNLP(problem, intervals, search)
    return _NLPS[key]


class EnergyDomainNLP:
    """The Hermite-Simpson NLP of eq. (11) on [E_c, E_f], built once.

    The energy span ``E_f - E_c`` is a parameter (:meth:`parameters`) and the initial state and
    the control bounds enter through the variable bounds (:meth:`bounds`), so one solver serves
    every initial state: the off-line solve, and full re-optimisation at every guidance cycle
    (the "NLP guidance" benchmark).

    ``search``: the dispersion ``p``, the q limit and the target (``R_f``, ``gamma_f``) are
    parameters too, so one NLP serves every problem of the vehicle, and its solvers are
    expanded to SX: each solve in about half the time of the MX graph, after a build of about
    60 ms per interval (2.5 s at 40) once a process. For searches that solve many problems;
    a single solve keeps the problem's own NLP, whose numbers are those every flight flies
    (the two agree to about 1e-12).
    """

    def __init__(self, problem, intervals, search=False):
        self.n, self.search = intervals, search
        nd = len(problem.dispersion)
        z, w = ca.SX.sym("z", 4), ca.SX.sym("w", 2)
        x = X_OFFSET + X_SCALE * z
        u = U_SCALE * w
        if search:  # the case's values are parameters: [E_f - E_c, p, q_max, R_f, gamma_f]
            th = ca.SX.sym("theta", nd + 4)
            d_e, p = th[0], th[1 : 1 + nd]
            c, path_inputs = problem.c_of_limit(x, p, th[1 + nd]), [z, w, th]
        else:  # the problem's own values are constants of it (the bits every flight's reference has)
            th = d_e = ca.SX.sym("d_e")
            p = problem.dispersion
            c, path_inputs = problem.c(x, p), [z, w]
        F = ca.Function("F", [z, w, th], [d_e * problem.f(x, u, p) / X_SCALE])
        G = ca.Function("G", [z, w, th], [d_e * problem.g(x, u, p) / _FUEL_SCALE])
        P = ca.Function("P", path_inputs, [ca.vertcat(c, problem.energy_rate(x, u, p))])
        self.hs = hs = _HermiteSimpson(F, G, intervals, 4, 2, ntheta=th.numel())
        n = intervals

        def thetas(k):  # the parameters at k points, where P takes them
            return [ca.repmat(hs.theta, 1, k)] if search else []

        path = ca.horzcat(P.map(n + 1)(hs.z, hs.w, *thetas(n + 1)), P.map(n)(hs.zm, hs.wm, *thetas(n)))
        x_end = X_OFFSET + X_SCALE * hs.z[:, -1]
        #: the path constraints (q, the energy-rate floor) at every point, and the state at E_f
        self.path, self.x_end = path, x_end
        #: the terminal conditions W at E_f
        self.terminal = (
            problem.w_of_target(x_end, hs.theta[2 + nd], hs.theta[3 + nd]) if search else problem.w(x_end)
        )
        self.g = ca.vertcat(hs.defects, self.terminal, ca.vec(path))
        n_def, n_w = hs.defects.numel(), 2
        #: the path constraints' bounds: q at most q_max, the energy rate at least its floor
        self.path_lbg = np.tile([-np.inf, MIN_ENERGY_RATE], path.shape[1])
        self.path_ubg = np.tile([0.0, np.inf], path.shape[1])
        self.lbg = np.concatenate([np.zeros(n_def + n_w), self.path_lbg])
        self.ubg = np.concatenate([np.zeros(n_def + n_w), self.path_ubg])
        self.x = ca.vertcat(ca.vec(hs.z), ca.vec(hs.w), ca.vec(hs.zm), ca.vec(hs.wm))
        self._solvers = {}  # by kind and options: IPOPT's set-up is 50 ms a solver

    def parameters(self, problem, e_c=None):
        """The NLP's parameter vector for ``problem`` solved from the energy ``e_c`` (its E0 by default)."""
        d_e = problem.ef - (problem.e0 if e_c is None else e_c)
        if not self.search:
            return np.array([d_e])
        return np.concatenate([[d_e], problem.dispersion, [problem.q_max_pa], problem.target_values])

    def solver(self, options):
        """An IPOPT solver of the NLP; call it with ``p =`` :meth:`parameters`."""
        return self._solver("plain", options)

    def _solver(self, kind, options):
        """The solver of ``kind`` with ``options``, built once: it keeps nothing from one call to the next."""
        key = (kind, repr(sorted(options.items())))
        if key not in self._solvers:
            if kind == "plain":
                nlp = {"x": self.x, "f": self.hs.cost, "g": self.g, "p": self.hs.theta}
            else:
                rho, x_ref = ca.MX.sym("rho"), ca.MX.sym("x_ref", self.x.numel())
                f = self.hs.cost + rho * ca.sumsqr(self.x - x_ref)
                nlp = {"x": self.x, "f": f, "g": self.g, "p": ca.vertcat(self.hs.theta, rho, x_ref)}
            name = "energy_domain" if kind == "plain" else "energy_domain_proximal"
            self._solvers[key] = ca.nlpsol(name, "ipopt", nlp, {**options, "expand": self.search})
        return self._solvers[key]

    def proximal_solver(self, options):
        """The NLP with a proximal term ``rho |x - x_ref|^2``; call it with ``p = [``:meth:`parameters`
        ``, rho, x_ref]``.

        The term makes the Hessian positive definite near ``x_ref``: from a seed
        that is close but not this NLP's own optimum (the time domain's), the
        plain NLP's first Newton steps are unbounded where its Hessian is
        indefinite, while a few proximal solves, warm primal and dual, walk to
        the optimum with multipliers that the last, plain solve can start from.
        """
        return self._solver("proximal", options)

    def grid(self, problem):
        """The NLP's energies for ``problem``: interval ends and midpoints, uniform on [E0, E_f]."""
        return problem.e0 + (problem.ef - problem.e0) * np.linspace(0, 1, 2 * self.n + 1)

    def pack(self, state, control):
        """The decision vector of normalised states (4, 2n + 1) and controls (2, 2n + 1) on :meth:`grid`."""
        zg, wg = (state - X_OFFSET[:, None]) / X_SCALE[:, None], control / U_SCALE[:, None]
        return self.hs.pack(zg[:, ::2], wg[:, ::2], zg[:, 1::2], wg[:, 1::2])

    def bounds(self, problem, z0):
        """Variable bounds of ``problem`` with the initial scaled state ``z0`` fixed."""
        n, hs = self.n, self.hs
        z_lo, z_hi = (X_LOWER - X_OFFSET) / X_SCALE, (X_UPPER - X_OFFSET) / X_SCALE
        lbz, ubz = np.tile(z_lo[:, None], (1, n + 1)), np.tile(z_hi[:, None], (1, n + 1))
        lbz[:, 0] = ubz[:, 0] = z0
        lbw = np.tile((problem.u_lower / U_SCALE)[:, None], (1, n + 1))
        ubw = np.tile((problem.u_upper / U_SCALE)[:, None], (1, n + 1))
        return hs.pack(lbz, lbw, lbz[:, 1:], lbw[:, :n]), hs.pack(ubz, ubw, ubz[:, 1:], ubw[:, :n])


#: the proximal weights of the continuation from a seed that is not the NLP's own optimum; 0: the plain NLP
PROXIMAL_WEIGHTS = (1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 0.0)
#: IPOPT's barrier strategies, each tried in turn for that continuation: neither solves every
#: mission of docs/missions.md alone (the monotone one fails m13, the adaptive one m03 and m33)
BARRIER_STRATEGIES = ("monotone", "adaptive")
#: the finer mesh tried, as a multiple of the one asked for, when that one does not solve
FINER_MESH_FACTOR = 3
COARSE_INTERVALS = 10  # mesh of the energy domain's own cold start, each mesh seeding one twice as fine


def solve_energy_domain(
    problem,
    intervals=DEFAULT_INTERVALS,
    guess=None,
    print_level=0,
    max_iterations=MAX_ITERATIONS,
    tolerance=TOLERANCE,
    fallback=True,
    search=False,
):
    """Solve eq. (11) over [E0, E_f] by Hermite-Simpson collocation and IPOPT.

    By the module's route (steps 1 to 4), each step only if the ones before failed.

    Parameters
    ----------
    problem : AscentProblem
    intervals : int
        Collocation intervals, uniform in E.
    guess : Trajectory, optional
        Initial guess.
    max_iterations, tolerance : int, float
        IPOPT's iteration cap and tolerance, per solve (``[optimizer]``).
    fallback : bool
        With a ``guess``: if its plain warm start fails, go on to the proximal
        solves and steps 3 and 4. A search over many seeds says False: it
        skips a seed that does not solve, and steps 3 and 4 do not depend on it.
    search : bool
        Solve on the vehicle's one NLP for every case, expanded to SX (:class:`EnergyDomainNLP`'s
        ``search``): for a search that solves many problems of one vehicle and mesh.

    Returns
    -------
    OptimalSolution
        With a :class:`Trajectory` of ``2 intervals + 1`` points and costates
        (``intervals`` says the mesh, which step 4 makes finer);
        ``extra["residuals"]``: what the last iterate violates;
        ``extra["attempts"]``: every solve made, seeds included.
    """
    settings = {"max_iterations": max_iterations, "tolerance": tolerance, "search": search}
    result, attempts = _energy_domain_route(problem, intervals, guess, fallback, print_level, settings)
    spent = sum(a["solve_time_s"] for a in attempts)
    if not (result.success or (guess is not None and not fallback)):
        result, more_s = _time_domain_route(problem, intervals, attempts, print_level, settings)
        spent += more_s
    result.solve_time_s, result.extra["attempts"] = spent, attempts
    return result


def _energy_domain_route(problem, intervals, guess, fallback, print_level, settings):
    """Steps 1 and 2 of :func:`solve_energy_domain`: ``(result, attempts)``, warm from ``guess``
    (then proximal solves from it, with ``fallback``), or the energy domain's own cold start."""
    if guess is None:
        result = _energy_domain_continuation(problem, intervals, print_level, **settings)
        return result, result.extra["attempts"]
    result = _energy_domain_on_mesh(problem, intervals, guess, (0.0,), print_level, **settings)
    attempts = [_attempt("energy domain, warm from the guess", result)]
    if fallback and not result.success:
        result = _proximal_continuation(
            problem, intervals, guess, "the guess", attempts, print_level, **settings
        )
    return result, attempts


def _time_domain_route(problem, intervals, attempts, print_level, settings):
    """Steps 3 and 4: ``(result, solve time)``: the time domain's cold start, then proximal solves
    of the energy domain from it, on the mesh asked for and then a finer one; ``attempts`` grows."""
    spent, cold = 0.0, None  # the cold time-domain solve, refined for each mesh
    timed = {k: v for k, v in settings.items() if k != "search"}  # the time domain's own NLP
    for n in dict.fromkeys([intervals, min(400, FINER_MESH_FACTOR * intervals)]):
        seed = time_domain_seed(problem, n, print_level, cold=cold, **timed)
        attempts += seed.extra["attempts"]
        spent += seed.solve_time_s
        if not seed.success:  # the cold start failed: a finer mesh starts from the same one
            return seed, spent
        cold = seed.extra["cold"]
        result = _proximal_continuation(
            problem, n, seed.trajectory, "the time domain", attempts, print_level, **settings
        )
        spent += result.solve_time_s
        if result.success:
            break
    return result, spent


def _proximal_continuation(problem, n, seed, source, attempts, print_level=0, **settings):
    """The energy domain walked from ``seed`` by proximal solves, with each barrier strategy until one solves.

    Appends each try to ``attempts``; the solution's ``solve_time_s`` counts them all.
    """
    spent = 0.0
    for strategy in BARRIER_STRATEGIES:
        result = _energy_domain_on_mesh(
            problem, n, seed, PROXIMAL_WEIGHTS, print_level, **settings, mu_strategy=strategy
        )
        spent += result.solve_time_s
        attempts.append(_attempt(f"energy domain, proximal from {source} ({strategy} barrier)", result))
        if result.success:
            break
    result.solve_time_s = spent
    return result


def _energy_domain_continuation(problem, n, print_level=0, **settings):
    """The energy domain from its own cold start on ``COARSE_INTERVALS``, each mesh seeding one twice as fine.

    Stops at the first mesh that fails; ``extra["attempts"]`` lists each mesh's solve.
    """
    if n <= COARSE_INTERVALS:
        result = _energy_domain_on_mesh(problem, n, None, (0.0,), print_level, **settings)
        result.extra["attempts"] = [_attempt("energy domain, cold", result)]
        return result
    coarse = _energy_domain_continuation(problem, max(COARSE_INTERVALS, n // 2), print_level, **settings)
    if not coarse.success:
        return coarse
    result = _energy_domain_on_mesh(problem, n, coarse.trajectory, (0.0,), print_level, **settings)
    result.extra["attempts"] = [*coarse.extra["attempts"], _attempt("energy domain, refined", result)]
    return result


def _energy_domain_on_mesh(problem, n, guess, weights, print_level=0, search=False, **settings):
    """The energy-domain NLP on ``n`` intervals from ``guess``: a solve per proximal weight.

    Each solve starts from the last one's primal and dual solution; a weight
    of 0 is the plain NLP. ``weights = (0,)``: one plain start. ``guess``
    None: the cold start of :func:`_cold_start`, without the warm-start options.
    ``settings``: :func:`ipopt_options`' iteration cap and tolerance; ``search``: the
    vehicle's one NLP (:func:`energy_domain_nlp`).
    """
    nlp = energy_domain_nlp(problem, n, search)
    hs = nlp.hs
    lbx, ubx = nlp.bounds(problem, (problem.x0 - X_OFFSET) / X_SCALE)
    grid_e = nlp.grid(problem)
    case = nlp.parameters(problem)
    if guess is None:
        _, xg, ug = _cold_start(problem, n)
    else:
        xg, ug = guess.state_at(grid_e).T, guess.control_at(grid_e).T
    x = nlp.pack(xg, ug)

    # A warm start keeps its active bounds only with a small initial barrier; after the first
    # solve, the duals are warm too. One solver per kind, built once.
    solvers, warm = {}, {} if guess is None else WARM_START_OPTIONS

    def solver_for(proximal, warm_duals):
        if (proximal, warm_duals) not in solvers:
            options = ipopt_options(print_level, **settings, **warm)
            if warm_duals:
                options["ipopt.warm_start_init_point"] = "yes"
            build = nlp.proximal_solver if proximal else nlp.solver
            solvers[proximal, warm_duals] = build(options)
        return solvers[proximal, warm_duals]

    duals, solve_time, iterations = {}, 0.0, 0
    for weight in weights:
        solver = solver_for(weight > 0, bool(duals))
        p = np.concatenate([case, [weight], x]) if weight > 0 else case
        t_start = time.perf_counter()
        sol = solver(x0=x, lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg, p=p, **duals)
        solve_time += time.perf_counter() - t_start
        stats = solver.stats()
        iterations += int(stats["iter_count"])
        if not stats["success"]:
            break
        x, duals = np.asarray(sol["x"]).ravel(), {"lam_x0": sol["lam_x"], "lam_g0": sol["lam_g"]}

    return _energy_domain_solution(problem, n, hs, grid_e, sol, stats, solve_time, iterations)


def energy_domain_trajectory(problem, hs, grid_e, sol):
    """An energy-domain NLP's solution ``sol`` (IPOPT's ``x`` and ``lam_g``) as a :class:`Trajectory`
    on ``grid_e``: its time along energy, its costate from the Simpson constraints' multipliers
    (the first rows of ``g`` in every NLP built on :class:`_HermiteSimpson`)."""
    zn, wn, zm, wm, _ = hs.unpack(sol["x"])
    state = (X_OFFSET[:, None] + X_SCALE[:, None] * interleave(zn, zm)).T
    control = (U_SCALE[:, None] * interleave(wn, wm)).T
    lam = np.asarray(sol["lam_g"]).ravel()
    return Trajectory(
        energy=grid_e,
        state=state,
        control=control,
        time_s=time_along_energy(problem, grid_e, state, control),
        mass_ref_kg=problem.vehicle.initial_mass_kg,
        costate=_costate_from_multipliers(lam[: hs.n_simpson].reshape(4, hs.n, order="F")),
        midpoints=True,
    )


def _energy_domain_solution(problem, n, hs, grid_e, sol, stats, solve_time, iterations):
    """IPOPT's energy-domain result as an :class:`OptimalSolution`: the trajectory with its time and
    costate (from the Simpson constraints' multipliers), and the last iterate's residuals."""
    traj = energy_domain_trajectory(problem, hs, grid_e, sol)
    time_s = traj.time_s
    result = OptimalSolution(
        trajectory=traj,
        fuel_kg=traj.fuel_kg,
        final_time_s=float(time_s[-1]),
        solve_time_s=solve_time,
        iterations=iterations,
        success=bool(stats["success"]),
        status=str(stats["return_status"]),
        intervals=n,
    )
    g = np.asarray(sol["g"]).ravel()
    n_def = hs.defects.numel()
    path = g[n_def + 2 :].reshape(-1, 2)
    result.extra["residuals"] = _residuals(problem, g[:n_def], g[n_def : n_def + 2], path[:, 0], path[:, 1])
    return result


def time_domain_seed(problem, intervals, print_level=0, cold=None, **settings):
    """The time-domain optimum on ``intervals``, cold on at most ``SEED_INTERVALS`` and refined.

    The seed of an energy-domain solve without a guess: the time domain has
    no division by dE/dtau, so its iterates stay well defined far from the
    optimum, and a seed on the energy domain's own mesh puts the corners
    where a control leaves its bound where that mesh has them. ``cold``: the
    cold solve, if already made (``extra["cold"]`` of an earlier seed).
    """
    attempts, cold_time = [], 0.0
    if cold is None:
        cold = solve_time_domain(problem, min(intervals, SEED_INTERVALS), None, print_level, **settings)
        attempts.append(_attempt("time domain, cold", cold))
        cold_time = cold.solve_time_s
    seed = cold
    if cold.success and intervals > cold.intervals:
        seed = solve_time_domain(problem, intervals, cold.trajectory, print_level, **settings)
        attempts.append(_attempt("time domain, refined", seed))
        seed.solve_time_s += cold_time
    seed.extra.update(attempts=attempts, cold=cold)
    return seed


def _attempt(method, solution):
    """One solve as a record of what was tried and what it ended on."""
    return {
        "method": method,
        "intervals": solution.intervals,
        "status": solution.status,
        "iterations": solution.iterations,
        "solve_time_s": solution.solve_time_s,
        "residuals": solution.extra.get("residuals", {}),
    }


def _residuals(problem, defects, terminal, q_ratio, energy_rate):
    """What an iterate violates, in named units: the worst of each kind of constraint."""
    return {
        "max_scaled_defect": float(np.max(np.abs(defects))),
        "terminal_altitude_m": float(terminal[0] * X_SCALE[0] * EARTH_RADIUS_M),
        "terminal_flight_path_deg": float(np.degrees(terminal[1] * X_SCALE[2])),
        "q_over_limit_pa": float(max(0.0, np.max(q_ratio)) * problem.q_max_pa),
        "min_energy_rate": float(np.min(energy_rate)),
    }


def _costate_from_multipliers(nu):
    """Costate of the unscaled energy-domain problem on the full grid.

    The multiplier of interval k's Simpson defect, with a minus sign, estimates
    the costate of the scaled problem over that interval (for the defect
    z_{k+1} - z_k - h/6 (...) the Lagrangian's stationarity in z_k is the
    discrete lambda' = -H_z with lambda = -nu); we place it at the interval midpoint,
    average neighbours at interior nodes and extrapolate linearly at the ends.
    Scaling back: lambda_x = (fuel scale / x scale) lambda_z, with the running
    cost in fuel units of mu per unit E (the factor d_e cancels between the
    independent variable and the cost).
    """
    n = nu.shape[1]
    nodes = np.empty((4, n + 1))
    nodes[:, 1:-1] = 0.5 * (nu[:, :-1] + nu[:, 1:])
    if n > 1:
        nodes[:, 0] = 1.5 * nu[:, 0] - 0.5 * nu[:, 1]
        nodes[:, -1] = 1.5 * nu[:, -1] - 0.5 * nu[:, -2]
    else:
        nodes[:, 0] = nodes[:, -1] = nu[:, 0]
    full = -interleave(nodes, nu)
    return (_FUEL_SCALE * full / X_SCALE[:, None]).T


def solve_time_domain(
    problem,
    intervals=DEFAULT_INTERVALS,
    guess=None,
    print_level=0,
    max_iterations=MAX_ITERATIONS,
    tolerance=TOLERANCE,
):
    """Solve the same problem in the time domain (eq. 1, SI) with free final time.

    States ``[h, v, gamma, m]`` scaled like the energy-domain ones; the target
    altitude, speed and flight-path angle are imposed at the free final time
    (which is E = E_f with the altitude condition), and the energy rate is
    held above the energy domain's floor. Uniform mesh in time.

    Parameters
    ----------
    guess : Trajectory, optional
        Initial guess, interpolated in time (a warm start). Without one, a
        cold start built from the boundary conditions (:func:`_cold_guess`).
    """
    n, cold = intervals, guess is None
    nlp = _TimeDomainNLP(problem, n)
    x_init = nlp.initial(_cold_guess(problem, n) if cold else guess)
    warm = {} if cold else WARM_START_OPTIONS
    options = ipopt_options(print_level, max_iterations, tolerance, **warm)
    hs = nlp.hs
    solver = ca.nlpsol("time_domain", "ipopt", {"x": hs.vars, "f": hs.cost, "g": nlp.g}, options)
    t_start = time.perf_counter()
    sol = solver(x0=x_init, lbx=nlp.lbx, ubx=nlp.ubx, lbg=nlp.lbg, ubg=nlp.ubg)
    return nlp.solution(sol, solver.stats(), time.perf_counter() - t_start)


class _TimeDomainNLP:
    """The time-domain Hermite-Simpson NLP of :func:`solve_time_domain`: its constraints and bounds,
    a guess on its grid, and its solution as the energy domain's :class:`OptimalSolution`."""

    def __init__(self, problem, n):
        vehicle, p = problem.vehicle, problem.dispersion
        self.problem, self.n = problem, n
        si_scale = np.array(
            [
                X_SCALE[0] * EARTH_RADIUS_M,
                X_SCALE[1] * VELOCITY_UNIT_MPS,
                X_SCALE[2],
                X_SCALE[3] * vehicle.initial_mass_kg,
            ]
        )
        z, w, th = ca.SX.sym("z", 4), ca.SX.sym("w", 2), ca.SX.sym("tf", 1)
        x_si = si_scale * z
        u = U_SCALE * w
        rhs = problem.dynamics.time_si(x_si, u, p)
        F = ca.Function("F", [z, w, th], [th * rhs / si_scale])
        G = ca.Function("G", [z, w, th], [-th * rhs[3] / (si_scale[3])])
        xn = normalised_from_si(vehicle, x_si)
        P = ca.Function("P", [z, w, th], [ca.vertcat(problem.c(xn, p), problem.energy_rate(xn, u, p))])
        hs = _HermiteSimpson(F, G, n, 4, 2, ntheta=1)
        path = ca.horzcat(
            P.map(n + 1)(hs.z, hs.w, ca.repmat(hs.theta, 1, n + 1)),
            P.map(n)(hs.zm, hs.wm, ca.repmat(hs.theta, 1, n)),
        )
        end = si_scale * hs.z[:, -1]
        target = np.array(
            [
                problem.target_altitude_m,
                problem.target_velocity_mps,
                np.radians(problem.target_flight_path_deg),
            ]
        )
        self.g = ca.vertcat(hs.defects, (end[:3] - target) / si_scale[:3], ca.vec(path))
        self.n_eq = n_eq = hs.defects.numel() + 3
        self.lbg = np.concatenate([np.zeros(n_eq), np.tile([-np.inf, MIN_ENERGY_RATE], path.shape[1])])
        self.ubg = np.concatenate([np.zeros(n_eq), np.tile([0.0, np.inf], path.shape[1])])
        # the energy domain's box on the state, in SI: it keeps iterates where the model is defined
        box_lo, box_hi = (
            si_from_normalised(vehicle, X_LOWER) / si_scale,
            si_from_normalised(vehicle, X_UPPER) / si_scale,
        )
        lbz, ubz = np.tile(box_lo[:, None], (1, n + 1)), np.tile(box_hi[:, None], (1, n + 1))
        lbz[:, 0] = ubz[:, 0] = si_from_normalised(vehicle, problem.x0) / si_scale
        lbw = np.tile((problem.u_lower / U_SCALE)[:, None], (1, n + 1))
        ubw = np.tile((problem.u_upper / U_SCALE)[:, None], (1, n + 1))
        self.lbx = hs.pack(lbz, lbw, lbz[:, 1:], lbw[:, :n], [1.0])
        self.ubx = hs.pack(ubz, ubw, ubz[:, 1:], ubw[:, :n], [1e4])
        self.hs, self.si_scale = hs, si_scale

    def initial(self, guess):
        """A trajectory's states, controls and final time on the NLP's uniform grid in time, within bounds."""
        n, si_scale, vehicle = self.n, self.si_scale, self.problem.vehicle
        tf_guess = guess.time_s[-1]
        t_grid = np.linspace(0, tf_guess, 2 * n + 1)
        e_of_t = np.interp(t_grid, guess.time_s, guess.energy)
        xg = si_from_normalised(vehicle, guess.state_at(e_of_t).T)
        zg, wg = xg / si_scale[:, None], guess.control_at(e_of_t).T / U_SCALE[:, None]
        x_init = self.hs.pack(zg[:, ::2], wg[:, ::2], zg[:, 1::2], wg[:, 1::2], [tf_guess])
        return np.clip(x_init, self.lbx, self.ubx)

    def solution(self, sol, stats, solve_time):
        """IPOPT's result as an :class:`OptimalSolution` on the energy grid, with its residuals."""
        problem, n, si_scale, hs = self.problem, self.n, self.si_scale, self.hs
        vehicle = problem.vehicle
        zn, wn, zm, wm, tf = hs.unpack(sol["x"])
        x_si_grid = si_scale[:, None] * interleave(zn, zm)
        t = np.linspace(0, float(tf[0]), 2 * n + 1)
        state = normalised_from_si(vehicle, x_si_grid).T
        e = energy(state.T)
        traj = Trajectory(
            energy=e,
            state=state,
            control=(U_SCALE[:, None] * interleave(wn, wm)).T,
            time_s=t,
            mass_ref_kg=vehicle.initial_mass_kg,
            midpoints=True,
        )
        result = OptimalSolution(
            trajectory=traj,
            fuel_kg=float(x_si_grid[3, 0] - x_si_grid[3, -1]),
            final_time_s=float(tf[0]),
            solve_time_s=solve_time,
            iterations=int(stats["iter_count"]),
            success=bool(stats["success"]),
            status=str(stats["return_status"]),
            intervals=n,
        )
        gv = np.asarray(sol["g"]).ravel()
        n_def = hs.defects.numel()
        pv = gv[self.n_eq :].reshape(-1, 2)
        # the altitude and flight-path rows are scaled as the energy domain's W is
        terminal = gv[n_def : n_def + 3][[0, 2]]
        result.extra["residuals"] = _residuals(problem, gv[:n_def], terminal, pv[:, 0], pv[:, 1])
        return result
