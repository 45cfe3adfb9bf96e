"""A C guidance step a flight-software engineer can take away.

:func:`generate` writes, from the one symbolic model:

* ``ascentguide_step.c`` and ``ascentguide_step.h``: CasADi-generated C of
  the whole correction step (linearise, assemble, banded LU with static
  pivots, line search, update), the function ``correction_step`` with CasADi's calling
  convention (``arg``, ``res``, integer and real work vectors);
* ``example.c`` and ``example_data.h``: a program that calls one step on a
  recorded guidance input, prints the outputs and times repeated calls;
* ``Makefile``.

The step has no dependency beyond libm. Its inputs and outputs are the
scaled arrays of :class:`ascentguide.guidance.correction.CorrectionGuidance`
(column-major, named by :data:`~ascentguide.guidance.correction.STEP_INPUTS`):
``Z`` (4 x N+1) scaled states at the nodes, ``Wp`` (2 x 2N+1)
scaled controls at nodes and midpoints, ``Lam`` (4 x N+1) costates,
``z_c`` (4) the scaled navigation state, ``p`` (4) the dispersion the model
assumes, ``s`` (N+1) the node energies, ``eta_prev``, ``tilt`` (6 x 2N+1)
and ``shift`` (4 x N+1), the offsets of an anchored guidance (zeros for
the paper's; see ``LinearTPBVP.offsets``; an anchored guidance's file also
holds ``anchor_offsets``, which computes them from the anchor sampled on the
nodes); and ``Z_new``,
``Wp_new``, ``Lam_new`` and ``stats`` = [step, eta, penalty, trial penalty,
delta p, cost, violation, |defects|, |W|, |z_0 - z_c|, |H_u|, 1 if the direction is finite]. Re-basing the
reference onto the new nodes and converting SI to scaled units are a few
lines each around it (``CorrectionGuidance.step_inputs``).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import casadi as ca
import numpy as np

from ..model.dynamics import FastCall
from ..native import (
    CFLAGS,
    cached_file,
    compile_objects,
    compile_shared,
    compiler,  # noqa: F401  (this module's API: codegen.compiler())
    external,
    require_compiler,
    text_key,
)
from .simd import lanes_source

STEP_NAME = "correction_step"
SOURCE = "ascentguide_step.c"


def _c_array(name, values):
    flat = np.asarray(values, float).ravel(order="F")
    body = ", ".join(repr(float(v)) for v in flat)
    return f"static const casadi_real {name}[{len(flat)}] = {{{body}}};\n"


EXAMPLE = r"""/* One correction step of ascentguide, from generated C.  Build: make; run: ./example */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "ascentguide_step.h"
#include "example_data.h"

static int by_value(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

int main(void) {
  static const casadi_real eta_prev[1] = {ETA_PREV};
  static casadi_real z_new[sizeof Z / sizeof Z[0]], wp_new[sizeof WP / sizeof WP[0]];
  static casadi_real lam_new[sizeof LAM / sizeof LAM[0]], stats[12];
  /* CasADi uses arg and res beyond the inputs and outputs as work space: size them by _work. */
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  correction_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  enum { MAX_ARG = 1024, MAX_IW = 100000, MAX_W = 1000000 };
  static const casadi_real *arg[MAX_ARG];
  static casadi_real *res[MAX_ARG];
  static casadi_int iw[MAX_IW];
  static casadi_real w[MAX_W];
  if (sz_arg > MAX_ARG || sz_res > MAX_ARG || sz_iw > MAX_IW || sz_w > MAX_W) {
    fprintf(stderr, "work vectors too small\n");
    return 1;
  }
  arg[0] = Z; arg[1] = WP; arg[2] = LAM; arg[3] = ZC; arg[4] = P; arg[5] = S; arg[6] = eta_prev;
  arg[7] = TILT; arg[8] = SHIFT;
  res[0] = z_new; res[1] = wp_new; res[2] = lam_new; res[3] = stats;
  if (correction_step(arg, res, iw, w, 0)) return 1;
  printf("stats");
  for (int i = 0; i < 12; ++i) printf(" %.17g", stats[i]);
  printf("\nZ_new");
  for (unsigned i = 0; i < sizeof z_new / sizeof z_new[0]; ++i) printf(" %.17g", z_new[i]);
  printf("\nWp_new");
  for (unsigned i = 0; i < sizeof wp_new / sizeof wp_new[0]; ++i) printf(" %.17g", wp_new[i]);
  printf("\nLam_new");
  for (unsigned i = 0; i < sizeof lam_new / sizeof lam_new[0]; ++i) printf(" %.17g", lam_new[i]);
  /* Each call timed on its own: the median is robust to the other work of a shared machine. */
  enum { REPEATS = 2000 };
  static double us[REPEATS];
  double total = 0;
  for (int k = 0; k < REPEATS; ++k) {
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    arg[0] = Z; arg[1] = WP; arg[2] = LAM; arg[3] = ZC; arg[4] = P; arg[5] = S; arg[6] = eta_prev;
    arg[7] = TILT; arg[8] = SHIFT;
    res[0] = z_new; res[1] = wp_new; res[2] = lam_new; res[3] = stats;
    correction_step(arg, res, iw, w, 0);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    us[k] = ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / 1e3;
    total += us[k];
  }
  qsort(us, REPEATS, sizeof us[0], by_value);
  printf("\nmicroseconds_per_step %.3f\n", total / REPEATS);
  printf("microseconds_per_step_median %.3f\n", us[REPEATS / 2]);
  printf("microseconds_per_step_min %.3f\n", us[0]);
  return 0;
}
"""

MAKEFILE = """CFLAGS ?= -O3 -ffp-contract=off
SOURCES = ascentguide_step.c {kernels}
example: example.c $(SOURCES) ascentguide_step.h example_data.h
\t$(CC) $(CFLAGS) -o example example.c $(SOURCES) -lm
libascentguide_step.so: $(SOURCES)
\t$(CC) $(CFLAGS) -fPIC -shared -o $@ $(SOURCES) -lm
clean:
\trm -f example libascentguide_step.so
"""


def generate(out_dir, guidance, navigation_state_si):
    """Write the C step, its header and kernels, an example program and a Makefile into ``out_dir``.

    Returns
    -------
    dict
        Paths written (``source``, ``kernels``, ...), and ``inputs``: the example's inputs as arrays.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    function = guidance.step_function()
    cg = ca.CodeGenerator(SOURCE, {"with_header": True})
    cg.add(function)
    if guidance.anchor is not None:  # the anchored guidance's offsets, from the anchor's samples
        cg.add(guidance.anchor.offsets_function)
    cg.generate(str(out) + "/")
    kernels = write_kernels(kernels_of(function), out)
    inputs = list(guidance.step_inputs(navigation_state_si).values())
    names = ("Z", "WP", "LAM", "ZC", "P", "S")
    data = "/* A recorded guidance input (scaled units, column-major). */\n"
    data += "".join(_c_array(n, v) for n, v in zip(names, inputs[:6]))
    data += f"#define ETA_PREV {float(inputs[6])!r}\n"
    data += "".join(_c_array(n, v) for n, v in zip(("TILT", "SHIFT"), inputs[7:]))
    (out / "example_data.h").write_text(data)
    (out / "example.c").write_text(EXAMPLE)
    (out / "Makefile").write_text(MAKEFILE.format(kernels=" ".join(k.name for k in kernels)))
    return {
        "source": out / SOURCE,
        "kernels": kernels,
        "header": out / "ascentguide_step.h",
        "example": out / "example.c",
        "inputs": inputs,
        "function": function,
    }


#: C sources of the vectorised kernels of :func:`lanes_map`, by function name
_KERNELS = {}
#: the kernels loaded in this process, by the hash of lanes_map's arguments
_LANES = {}


def lanes_map(function, n, shared=(), windows=None, cache_dir=None, exact=False):
    """``function.map(n)`` as vectorised C (:mod:`.simd`), compiled once and loaded (``casadi.external``).

    Equal to CasADi's map to rounding where glibc's vector libm serves it
    (x86-64, AVX2, glibc >= 2.35), and to the bit elsewhere or when
    ``exact``. ``windows``: inputs read in overlapping windows, as in
    :func:`~ascentguide.guidance.correction.tpbvp.plain_map`. Used in an
    MX function, it is linked into that function's generated C by
    :func:`compiled` and written beside it by :func:`generate`. Needs a C
    compiler.
    """
    windows = dict(windows or {})
    memo = text_key(
        function.serialize() + repr((n, tuple(shared), sorted(windows.items()), str(cache_dir), exact))
    )
    if memo in _LANES:
        return _LANES[memo]
    # Named by the hash of its own source, so that a changed emitter is compiled afresh.
    unnamed = lanes_source(function, "ag_kernel", n, shared, exact, windows)
    name = f"{function.name()}_lanes_{text_key(unnamed)}"
    _KERNELS[name] = unnamed.replace("ag_kernel", name)

    def build(tmp):
        (source,) = write_kernels({name: _KERNELS[name]}, tmp)
        return compile_shared(source)

    _LANES[memo] = ca.external(name, str(cached_file(f"{name}.so", build, cache_dir)))
    return _LANES[memo]


def kernels_of(function):
    """The :func:`lanes_map` kernels that ``function`` calls: ``{name: C source}``."""
    called = function.find_functions() if function.is_a("MXFunction") else []
    return {f.name(): _KERNELS[f.name()] for f in called if f.name() in _KERNELS}


def write_kernels(kernels, directory):
    """Write ``{name: C source}`` as ``directory/name.c``; returns the paths."""
    paths = []
    for name, text in kernels.items():
        paths.append(Path(directory) / f"{name}.c")
        paths[-1].write_text(text)
    return paths


def compiled(function, cache_dir=None, flags=CFLAGS):
    """``function`` as generated C, compiled once and loaded back (``casadi.external``).

    Returns it wrapped in a :class:`~ascentguide.model.dynamics.FastCall`: call
    ``.outputs(...)``, a few us of overhead instead of about 10 per argument.
    The library is named by the hash of the function's serialised form, so a
    changed function is compiled afresh and an unchanged one is loaded from
    ``cache_dir`` (default :data:`ascentguide.native.CACHE_DIR`), by any
    process. It is written atomically: concurrent workers may compile the
    same function, never read half a library. The
    :func:`lanes_map` kernels it calls are compiled into it. ``flags``: the
    compiler's for the function itself (the kernels are always -O3).
    """
    kernels = kernels_of(function)
    return FastCall(external(function, lambda tmp: write_kernels(kernels, tmp), cache_dir, flags=flags))


def load_step(library):
    """The compiled step, callable like the CasADi function it was generated from."""
    return ca.external(STEP_NAME, str(library))


def build_example(out_dir, kernels=()):
    """Compile and run the example, with the ``kernels`` of :func:`generate`; returns its parsed output."""
    out = Path(out_dir)
    exe = out / "example"
    objects = compile_objects([out / "example.c", out / SOURCE, *kernels], CFLAGS)
    subprocess.run([require_compiler(), *CFLAGS, "-o", str(exe), *objects, "-lm"], check=True, cwd=out)
    text = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout
    parsed = {}
    for line in text.splitlines():
        key, *values = line.split()
        parsed[key] = np.array([float(v) for v in values])
    return parsed
