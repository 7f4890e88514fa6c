"""512-bit SIMD for a process that simulates populations (the tuner): asked for before numba compiles anything.

On AVX-512 CPUs LLVM still compiles for 256-bit vectors by default (its "prefer-256-bit" tuning: 512-bit
instructions lower the core's clock for a while after use, which slows the scalar code around them). The plant's
lane kernel (rov_sim.plant: 8 vehicles per block) is one 512-bit register wide, so a process that spends its
time there gains by asking LLVM for the wide vectors: NUMBA_CPU_FEATURES = the host's features +
"-prefer-256-bit". The results are the same bit for bit: no fast-math flag lets LLVM reassociate, so each lane
computes exactly what it computed in a narrower vector (asserted by test/unit/test_simd.py on this machine).

Measured on this 2-core AVX-512 VM, a wide and a default process alternating, generation by generation (one
batched evaluation of 47 offspring, then 2 single-vehicle episodes, 30 rounds): the batched episodes 4-12 %
faster, the single-vehicle episodes 4-6 % slower (the clock penalty, with no wide lanes to pay for it). So it
is for the population processes only (`rov-dp tune`, its Dask workers, bench_tuner.py), never a node's: a
node's single vehicle runs the scalar path of every kernel.

Numba fixes its target when the first @njit function is decorated, i.e. when the first module of ours is
imported: call `wide_vectors()` before that. Numba then caches this second compilation beside the default
one (its cache key includes the CPU features), so the first wide run on a machine compiles once more.
"""
from __future__ import annotations

import os
import sys

__all__ = ["describe", "wide_vectors", "wide_vectors_active"]

_NARROW = "-prefer-256-bit"
OPT_OUT = "ROV_DP_WIDE_VECTORS"     # "0" keeps the default 256-bit vectors
_WIDE = "512-bit vectors (AVX-512)"
_applied = False


def wide_vectors() -> tuple[bool, str]:
    """Ask numba for 512-bit vectors in this process if the CPU has AVX-512 and numba has compiled nothing yet.
    Returns (applied, why): a user's own NUMBA_CPU_NAME / NUMBA_CPU_FEATURES, ROV_DP_WIDE_VECTORS=0, no AVX-512,
    or a numba target already set up all leave everything as it was. Calling it again repeats the answer."""
    global _applied
    if _applied:
        return True, _WIDE
    if os.environ.get(OPT_OUT, "1").strip() == "0":
        return False, f"{OPT_OUT}=0"
    if _NARROW in os.environ.get("NUMBA_CPU_FEATURES", "").split(","):
        return True, _WIDE + ", inherited from the parent process"
    if os.environ.get("NUMBA_CPU_NAME") or os.environ.get("NUMBA_CPU_FEATURES"):
        return False, "NUMBA_CPU_NAME / NUMBA_CPU_FEATURES set by the user"
    if "numba" in sys.modules:
        from numba.core import registry
        if "_toplevel_target_context" in vars(registry.cpu_target):
            return False, "numba's CPU target was set up before the call (a kernel module was imported)"
    from numba.core import config
    from numba.core.codegen import get_host_cpu_features
    features = get_host_cpu_features()
    if "+avx512f" not in features.split(","):
        return False, "the CPU has no AVX-512"
    os.environ["NUMBA_CPU_FEATURES"] = f"{features},{_NARROW}"
    config.reload_config()          # numba re-reads its environment; the target is created from it later
    _applied = True
    return True, _WIDE


def describe(applied: bool, why: str) -> str:
    """A `wide_vectors()` answer as one line for a log: the target the kernels get, and why."""
    return why if applied else f"256-bit vectors ({why})"


def wide_vectors_active() -> bool:
    """Whether numba's kernels in this process compile for 512-bit vectors (sets numba's target up if needed)."""
    from numba.core import registry
    features = registry.cpu_target.target_context.codegen()._tm_features.split(",")
    return "+avx512f" in features and _NARROW in features
