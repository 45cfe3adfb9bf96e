"""Generated C, compiled once and loaded back: the machinery the compiled paths share.

CasADi writes C of a function (``casadi.CodeGenerator``); the system's C
compiler builds a shared library of it; ``casadi.external`` loads it back as
a function like the one it was generated from. Libraries are cached on disk
by the hash of the function's serialised form (:data:`CACHE_DIR`), written
atomically, so that concurrent workers never read half a library.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

#: no contraction into fused multiply-adds: the C must round like CasADi's virtual machine
CFLAGS = ("-O3", "-ffp-contract=off")
#: where compiled libraries are kept (``ASCENTGUIDE_CACHE`` overrides it)
CACHE_DIR = Path(os.environ.get("ASCENTGUIDE_CACHE", Path.home() / ".cache" / "ascentguide")) / "c"


def compiler():
    """The system's C compiler, or None."""
    return shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")


def require_compiler():
    """The system's C compiler; RuntimeError if there is none."""
    cc = compiler()
    if cc is None:
        raise RuntimeError("no C compiler (cc, gcc or clang) on PATH")
    return cc


def compile_objects(sources, flags):
    """Each C source compiled to a position-independent object beside it.

    The shared library and the example program of one generated step link
    the same objects: generated C of the unrolled step takes about a minute
    to compile at -O3. Each object is kept in :data:`CACHE_DIR` by the hash of
    its source, the local headers it includes, the flags and the compiler, so
    it is compiled once a machine.
    """
    cc, objects = require_compiler(), []
    for source in map(Path, sources):
        key = text_key(_with_local_headers(source) + repr(tuple(flags)) + cc)
        target = source.with_suffix(".o")

        def build(tmp, source=source):
            built = tmp / "object.o"
            subprocess.run([cc, *flags, "-fPIC", "-c", "-o", str(built), str(source)], check=True)
            return built

        shutil.copyfile(cached_file(f"objects/{source.stem}_{key}.o", build), target)
        objects.append(str(target))
    return objects


def _with_local_headers(source):
    """``source``'s text and that of each ``#include "name"`` found beside it, recursively.

    The example's recorded input is a header (``example_data.h``): an object
    keyed by its own source alone would keep an earlier input compiled in.
    """
    texts, pending, seen = [], [Path(source)], set()
    while pending:
        path = pending.pop()
        if path in seen or not path.is_file():
            continue
        seen.add(path)
        texts.append(path.read_text())
        pending += [path.parent / name for name in _LOCAL_INCLUDE.findall(texts[-1])]
    return "\n".join(texts)


_LOCAL_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"]+)"', re.MULTILINE)


def compile_shared(source, flags=CFLAGS, extra=()):
    """Compile generated C (and the ``extra`` sources) into a shared library next to it; returns its path."""
    source = Path(source)
    library = source.with_suffix(".so")
    return link_shared(library, compile_objects([source, *extra], flags), flags)


def link_shared(library, objects, flags=CFLAGS):
    """Link compiled ``objects`` into the shared ``library`` (with libm); returns its path."""
    subprocess.run([require_compiler(), *flags, "-shared", "-o", str(library), *objects, "-lm"], check=True)
    return library


def text_key(text):
    """A short hash of ``text``: the name of what is built from it."""
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def cached_file(name, build, cache_dir=None):
    """``cache/name``, made by ``build(path)`` once, atomically, if it is not there yet."""
    target = Path(cache_dir or CACHE_DIR) / name
    if not target.exists():
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
            os.replace(build(Path(tmp)), target)
    return target


#: the libraries loaded in this process, by the hash of their function
_LOADED = {}


def external(function, extra=None, cache_dir=None, jacobian=False, flags=CFLAGS):
    """``function`` as generated C, compiled once (cached on disk) and loaded back (``casadi.external``).

    ``extra(tmp)``: more C sources the library needs, written into the build
    directory ``tmp`` (the vectorised kernels of the guidance's step, say).
    ``cache_dir``: where the library is kept, :data:`CACHE_DIR` by default.
    ``jacobian``: the library also holds the function's Jacobian (``jac_`` +
    its name), so that CasADi can differentiate the loaded function once
    (an integrator's set-up asks for it). ``flags``: the compiler's (a large
    function compiles in a fraction of the time at -O0 or -O1).
    """
    import casadi as ca  # here: the scenario's check of a compiler needs no CasADi

    built = str(jacobian) + repr(tuple(flags))
    key = text_key(function.serialize() + str(cache_dir) + built)
    if key not in _LOADED:

        def build(tmp):
            cg = ca.CodeGenerator(f"{function.name()}.c")
            cg.add(function)
            if jacobian:
                cg.add(function.jacobian())
            cg.generate(str(tmp) + "/")
            sources = extra(tmp) if extra is not None else ()
            main = tmp / f"{function.name()}.c"
            objects = compile_objects([main], flags) + compile_objects(sources, CFLAGS)
            return link_shared(main.with_suffix(".so"), objects, flags)

        name = f"{function.name()}_{text_key(function.serialize() + built)}.so"
        library = cached_file(name, build, cache_dir)
        _LOADED[key] = ca.external(function.name(), str(library))
    return _LOADED[key]
