"""Benchmark of the offline closed loop (rov_dp.simulation.closed_loop.simulate); prints its figures. `make bench` runs it.

1. One vehicle, the paper's 60 s scenario, L1 at Ts = 0.1 s, plant step 0.01 s: wall time and real-time factor
   (target >= 100x, i.e. <= 0.6 s), with the time per component (instrumented run).
2. 64 vehicles in one call (batch 64, common random numbers): us per vehicle per plant step.
3. The GA's workload (batch 50, 60 s, record=False): seconds per generation and for 50 generations
   (target <= 60 s), best and median of 3.
The PID baseline at its 5 ms period (12000 control steps) is timed too. The machine is shared: the load average
is printed, and the main thread's CPU time next to the wall time (other processes inflate it less).
test/benchmarks/bench_tuner.py compares the batched GA with the same episodes run one at a time.
"""
from __future__ import annotations

import os
import time

import numpy as np

from rov_dp.simulation.closed_loop import build, simulate


def _best(fn, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _instrument(setup):
    """Wrap the components' per-step methods with timers (instance attributes shadow the methods)."""
    plant, current, faults, sensors = next(iter(setup.worlds.values()))
    acc = {}

    def wrap(obj, name, label):
        f = getattr(obj, name)

        def timed(*a, **k):
            t0 = time.perf_counter()
            r = f(*a, **k)
            acc[label] = acc.get(label, 0.0) + time.perf_counter() - t0
            return r
        setattr(obj, name, timed)

    wrap(plant, "step", "plant.step (one call of n=10 steps)")
    wrap(sensors, "step", "sensors.step")
    wrap(setup.kf, "predict", "kalman.predict")
    wrap(setup.kf, "update", "kalman.update")
    wrap(setup.ctrl, "update", "controller.update")
    wrap(setup.allocator, "allocate", "allocation")
    return acc


def _runs(fn, repeat=3):
    """(wall, main-thread CPU) of each of `repeat` runs."""
    out = []
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.thread_time()
        fn()
        out.append((time.perf_counter() - w0, time.thread_time() - c0))
    return out


def main():
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores (shared machine)")
    st = build(controller="l1")
    simulate(setup=st, duration=2.0)                      # compile / warm caches
    wall = _best(lambda: simulate(setup=st))
    print(f"1 vehicle, 60 s paper scenario, L1 (Ts 0.1 s, plant dt 0.01 s): {wall:.3f} s wall, "
          f"{60.0 / wall:.0f}x real time (target >= 100x, <= 0.6 s); {wall / 600 * 1e6:.0f} us per control step")
    acc = _instrument(st)
    t0 = time.perf_counter()
    simulate(setup=st)
    total = time.perf_counter() - t0
    for k, v in sorted(acc.items(), key=lambda kv: -kv[1]):
        print(f"    {k:<36} {v:6.3f} s  {v / 600 * 1e6:7.1f} us/control step  ({100 * v / total:4.1f} %)")
    rest = total - sum(acc.values())
    print(f"    {'closed loop itself (+ timers)':<36} {rest:6.3f} s  {rest / 600 * 1e6:7.1f} us/control step  "
          f"({100 * rest / total:4.1f} %)")

    stp = build(controller="pid")
    simulate(setup=stp, duration=0.1)
    wall = _best(lambda: simulate(setup=stp), repeat=1)
    print(f"1 vehicle, 60 s, PID at its 5 ms period (plant dt 5 ms, 12000 control steps): {wall:.2f} s wall, "
          f"{60.0 / wall:.0f}x real time")

    for N in (64,):
        sb = build(controller="l1", batch=N)
        simulate(setup=sb, duration=1.0)
        wall = _best(lambda: simulate(setup=sb), repeat=2)
        print(f"batch {N} in one call, 60 s: {wall:.2f} s wall; {wall / (N * 6000) * 1e6:.2f} us per vehicle-step "
              f"(plant step 0.01 s), {wall / (N * 600) * 1e6:.1f} us per vehicle-control-step")

    sg = build(controller="l1", batch=50)
    simulate(setup=sg, duration=1.0, record=False)
    runs = _runs(lambda: simulate(setup=sg, record=False))
    walls = sorted(w for w, _ in runs)
    print(f"GA workload: batch 50, 60 s, record=False: best {walls[0]:.3f} s, median {walls[len(walls) // 2]:.3f} s "
          f"per generation (main-thread CPU {min(c for _, c in runs):.2f} s) -> {50 * walls[0]:.0f} s "
          f"(median {50 * walls[len(walls) // 2]:.0f} s) for 50 generations (target <= 60 s)")
    print(f"load average {os.getloadavg()[0]:.2f}")

if __name__ == "__main__":
    main()
