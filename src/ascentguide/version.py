"""The package's version, in one place (``pyproject.toml`` reads it from here), and the platform."""

__version__ = "0.5.0.dev0"


def platform_fingerprint():
    """What a flight's last bits depend on: the package versions and the CPU.

    The same draw flown on another CPU or another build of NumPy or CasADi
    can differ in its last bits, and the closed loop's discrete decisions
    (active sets, line-search acceptance, the end game's trigger) can grow
    that into a different flight (``docs/montecarlo.md``). A campaign records
    this, so that a replay elsewhere says so.
    """
    import platform
    from importlib.metadata import PackageNotFoundError, version

    def installed(name):
        try:
            return version(name)
        except PackageNotFoundError:
            return ""

    cpu, flags = platform.processor(), set()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            for line in info:
                key, _, value = line.partition(":")
                if key.strip() == "model name":
                    cpu = value.strip()
                elif key.strip() == "flags":
                    flags = set(value.split())
                    break
    except OSError:
        pass
    return {
        "ascentguide": __version__,
        "python": platform.python_version(),
        **{name: installed(name) for name in ("numpy", "scipy", "casadi")},
        "machine": platform.machine(),
        "cpu": cpu,
        "avx512f": "avx512f" in flags,
    }
