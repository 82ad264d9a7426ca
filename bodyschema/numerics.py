"""The same config and seed give the same bytes on any x86-64 host: the numeric kernels are pinned at import.

Three libraries choose their machine code from the host CPU at run time, and a DIRECT-L run follows its
criterion's maximum: a last-bit difference in one proposal's gain can send the whole run down another
path. Measured on an AMD EPYC: left to its own choices (OpenBLAS Haswell, numba znver3 with FMA), 17 of
the 20 committed Fig. 3 rls_direct runs left their path within ten observations, and OpenBLAS's kernel
alone, or numba's use of FMA alone, moves a run. So every host is pinned to one level, each variable only
if not set already: Sandybridge's (AVX, the x86-64 CPUs of 2011 on).

- **OpenBLAS** (numpy's and scipy's BLAS and LAPACK): ``OPENBLAS_CORETYPE=Sandybridge``, its AVX kernels.
- **numba**: ``NUMBA_CPU_NAME=sandybridge`` with that CPU's own instruction set (AVX, no FMA), not the
  host's: the criterion kernel is compiled with ``fastmath`` contraction and reassociation, so FMA or
  wider vectors would round or sum differently.
- **numpy's own SIMD loops**: its AVX2 and AVX-512 targets are disabled (``NPY_DISABLE_CPU_FEATURES``),
  so every host runs numpy's baseline loops (an AVX-512 host's float64 sin, cos and exp round differently).

The cost, measured by ``scripts/bench_selection.py`` in one run each: the compiled criterion 35.3x the
oracle's speed instead of 38.3x (Haswell's level), and a 1000-evaluation DIRECT-L selection 7.4 ms
against 7.5 ms, the same within noise. Pinning happens only on x86-64 Linux whose ``/proc/cpuinfo`` shows
AVX, and only if numpy has not been imported yet (``bodyschema/__init__`` imports this module first).
``BODYSCHEMA_HOST_KERNELS=1`` keeps the host's choice. :func:`platform_facts` says what a run actually
used; every run writes it into its ``complete.json``. Other architectures (aarch64) keep their host
kernels and are not bit-compatible with x86-64 results.
"""

from __future__ import annotations

import functools
import os
import platform
import sys
from importlib import metadata

__all__ = ["pin_kernels", "platform_facts", "openblas_cores", "OPENBLAS_CORE", "NUMBA_CPU"]

OPENBLAS_CORE = "Sandybridge"
NUMBA_CPU = "sandybridge"
#: the CPU flags the pinned kernels execute (Sandybridge: AVX, SSE4.2, POPCNT, XSAVE)
_REQUIRED_FLAGS = frozenset({"avx", "sse4_1", "sse4_2", "popcnt", "xsave"})
#: numpy's dispatch targets above its baseline: named by x86-64 level from numpy 2.4, by feature before
_NUMPY_ABOVE_BASELINE = {True: "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
                         False: "F16C FMA3 AVX2 AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX "
                                "AVX512_CNL AVX512_ICL AVX512_SPR"}  # fmt: skip
_LIBRARIES = ("numpy", "scipy", "numba", "llvmlite", "nlopt", "pandas", "hydra-core")


def _cpu_info(path: str = "/proc/cpuinfo") -> tuple[str, frozenset[str]]:
    """The first processor's model name and flags from ``path`` ('', {} where there is none)."""
    model, flags = "", frozenset()
    try:
        with open(path, encoding="utf-8", errors="replace") as handle:
            for line in handle:
                key, _, value = line.partition(":")
                key = key.strip()
                if key == "model name" and not model:
                    model = value.strip()
                elif key == "flags" and not flags:
                    flags = frozenset(value.split())
                if model and flags:
                    break
    except OSError:
        pass
    return model, flags


def _numpy_levels(version: str) -> bool:
    """Whether numpy ``version`` names its x86 dispatch targets by level (X86_V4; numpy >= 2.4)."""
    major, minor = (int(part) for part in version.split(".")[:2])
    return (major, minor) >= (2, 4)


def pin_kernels(environ=os.environ, machine: str | None = None, cpuinfo: str = "/proc/cpuinfo",
                modules=sys.modules) -> dict[str, str]:
    """Set the kernel-choosing environment variables in ``environ`` unless set already; returns what it set.

    Nothing is set when ``BODYSCHEMA_HOST_KERNELS`` is 1, off x86-64, without the pinned kernels'
    instructions in ``cpuinfo``, or once numpy is in ``modules`` (OpenBLAS has chosen by then).
    """  # fmt: skip
    machine = platform.machine() if machine is None else machine
    if environ.get("BODYSCHEMA_HOST_KERNELS", "0") == "1" or machine.lower() not in ("x86_64", "amd64"):
        return {}
    if "numpy" in modules or not _REQUIRED_FLAGS <= _cpu_info(cpuinfo)[1]:
        return {}
    wanted = {"OPENBLAS_CORETYPE": OPENBLAS_CORE, "NUMBA_CPU_NAME": NUMBA_CPU, "NUMBA_CPU_FEATURES": ""}
    try:
        wanted["NPY_DISABLE_CPU_FEATURES"] = _NUMPY_ABOVE_BASELINE[_numpy_levels(metadata.version("numpy"))]
    except (metadata.PackageNotFoundError, ValueError):
        pass  # an unreadable numpy version: its own dispatch stays
    if "NUMBA_CPU_NAME" in environ:  # the user's numba target comes with the user's features
        del wanted["NUMBA_CPU_NAME"], wanted["NUMBA_CPU_FEATURES"]
    chosen = {name: value for name, value in wanted.items() if name not in environ}
    environ.update(chosen)
    return chosen


def openblas_cores(pools: list[dict]) -> list[str]:
    """The kernel (core type) each loaded OpenBLAS uses, sorted, from ``threadpoolctl.threadpool_info()``;
    other libraries (MKL, BLIS, OpenMP) are not OpenBLAS and have no core type."""
    return sorted({pool.get("architecture") or "?" for pool in pools if pool.get("internal_api") == "openblas"})


@functools.cache  # the kernels are chosen once per process: a worker running many jobs asks once
def platform_facts() -> dict:
    """What computed this process's numbers: CPU, the kernels OpenBLAS, numba and numpy chose, library versions.

    A JSON-able dict; two runs with equal ``kernels`` and ``versions`` give the same bytes for one config.
    """
    import numba.core.config
    import numpy
    import threadpoolctl
    from llvmlite import binding

    blas = openblas_cores(threadpoolctl.threadpool_info())
    simd = numpy._core._multiarray_umath.__cpu_dispatch__ if hasattr(numpy, "_core") else []
    found = numpy._core._multiarray_umath.__cpu_features__ if hasattr(numpy, "_core") else {}
    versions = {}
    for name in _LIBRARIES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "machine": platform.machine(),
        "cpu": _cpu_info()[0] or platform.processor(),
        "host_cpu": binding.get_host_cpu_name(),
        "kernels": {
            "openblas": blas,
            "numba_cpu": numba.core.config.CPU_NAME or binding.get_host_cpu_name(),
            "numba_features": "host" if numba.core.config.CPU_FEATURES is None else numba.core.config.CPU_FEATURES,
            "numpy_simd": [name for name in simd if found.get(name)],
        },
        "python": platform.python_version(),
        "versions": versions,
    }
