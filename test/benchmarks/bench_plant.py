"""Plant step cost (fused thruster + RK4 numba kernel): us per vehicle-step and real-time factor at dt = 0.01 s.

Targets (issue 2, this 2-core machine): one vehicle >= 200x real time; batch of 1024 <= 2 us per vehicle-step.
Best of 5 repeats, after a warm-up step (numba compiles/loads its cache on the first call). Also printed: the same
in 10-step calls (`step(n=10)`, how the closed loop and the tuner call it with the inputs held over a control
period), where the per-call work (thruster map, wrench projections, Python) is shared by ten RK4 steps and the
kernel's SIMD lanes (rov_sim.plant) show.
"""
import time

import numpy as np

from rov_sim.plant import Plant

DT = 0.01


def bench(batch: int, steps: int, n: int = 1) -> float:
    plant = Plant(dt=DT, batch=batch)
    rng = np.random.default_rng(0)
    V = rng.uniform(-0.3, 0.3, size=(batch, 8))
    current = np.array([0.21, 0.21, 0.05])
    plant.step(V, current, n=n)
    best = np.inf
    for _ in range(5):
        plant.reset()
        t0 = time.perf_counter()
        for _ in range(steps // n):
            plant.step(V, current, n=n)
        best = min(best, (time.perf_counter() - t0) / (steps // n * n))
    return best


def main():
    print(f"{'batch':>6} {'us/vehicle-step':>16} {'sim s / wall s':>15}")
    results = {}
    for batch, steps in ((1, 3000), (64, 1000), (1024, 200)):
        per_call = bench(batch, steps)
        results[batch] = per_call
        print(f"{batch:>6} {per_call / batch * 1e6:>16.2f} {DT / per_call:>15.1f}")
    print("in 10-step calls:")
    for batch, steps in ((1, 3000), (47, 2000), (1024, 400)):
        print(f"{batch:>6} {bench(batch, steps, n=10) / batch * 1e6:>16.2f}")
    one_rtf = DT / results[1]
    big_us = results[1024] / 1024 * 1e6
    print(f"target one vehicle >= 200x real time: {one_rtf:.0f}x {'PASS' if one_rtf >= 200 else 'MISS'}")
    print(f"target batch 1024 <= 2 us/vehicle-step: {big_us:.2f} us {'PASS' if big_us <= 2 else 'MISS'}")


if __name__ == "__main__":
    main()
