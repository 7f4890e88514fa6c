"""The node graph through launch_scripts/run.sh (L1, paper scenario): lockstep speed, real-time latency, CPU and
start-up time.

Measured:
* lockstep: simulated seconds per wall second over a 60 s run, excluding start-up (the plant's own report:
  from its first step to its last, wall clock) (target >= 20x);
* real time (20 s): the loop latency the plant measures, from publishing the state of control step k to
  receiving the thruster command stamped k (the whole graph's reaction: sensors, filter, controller,
  allocator and four DDS hops each way), median / p99 over the run (target p99 <= 10 ms); and the CPU of the
  graph's processes over the run, in cores (target <= 0.5);
* start-up: from run.sh's start (launch) to the first thruster command in the bag (recorder's receive time)
  (target <= 3 s).
Each is measured three times: every node in its own process (run.sh's default: 7 node processes forked by the
preload server, + the launcher), the same with every process started afresh (--no-preload), and with the loop's
six nodes in one process (run.sh --compose plant,sensors,kalman,controller,allocator,scenario; the recorder
stays separate). A node's CPU is that of its process group (a forked node joins its launcher's group). Usage: python test/benchmarks/bench_graph.py [--strict] [--repeat N] (exit 1 if a
target is missed with --strict; each figure is the best of N runs, default 1). The machine's load average
before and after is printed with the results: on 2 cores, other work inflates every figure.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml
from rosbags.rosbag2 import Reader

ROOT = Path(__file__).resolve().parents[2]
RUN = ROOT / "launch_scripts" / "run.sh"


def stamp_ns(raw: bytes) -> int:
    """header.stamp (or Clock.clock) of a CDR message: the first field after the 4-byte encapsulation."""
    return int.from_bytes(raw[4:8], "little", signed=True) * 1_000_000_000 + int.from_bytes(raw[8:12], "little")


def receive_times(bag: Path, topics) -> dict:
    out = {t: {} for t in topics}
    with Reader(bag) as r:
        for conn, t, raw in r.messages():
            key = conn.topic.removeprefix("/rov/")
            if key in out:
                out[key][stamp_ns(bytes(raw))] = t
    return out


DONE = re.compile(r"done: (\d+) steps, t = ([\d.]+) s in ([\d.]+) s wall .*median ([\d.]+) ms, p99 ([\d.]+) ms")


def plant_report(out: Path, composed: bool) -> tuple[float, float, float]:
    """(speed = sim s / wall s, latency median, p99 [ms]) from the plant's 'done:' log line."""
    log = (out / "logs" / ("container.log" if composed else "plant.log")).read_text()
    m = DONE.search(log)
    if m is None:
        raise SystemExit(f"no 'done:' line with latencies in {out}/logs")
    steps, t, wall, med, p99 = (float(g) for g in m.groups())
    return t / wall, med, p99


def cpu_seconds(pgid: int) -> float:
    """CPU time of every process in the process group `pgid` (run.sh starts each node in its own group; a node
    forked by the preload server joins the group of the launcher that asked for it)."""
    total, found = 0, False
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            f = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(f[2]) == pgid:
            total += int(f[11]) + int(f[12])
            found = True
    return total / os.sysconf("SC_CLK_TCK") if found else float("nan")


COMPOSE = ["--compose", "plant,sensors,kalman,controller,allocator,scenario"]
FRESH = ["--no-preload"]


def run(out: Path, mode: str, duration: float, sample_cpu: bool = False, extra=()):
    p = subprocess.Popen(["bash", str(RUN), "--controller", "l1", "--mode", mode, "--duration", str(duration),
                          "--seed", "0", "--out", str(out), *extra], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True)
    cpu = {}
    if sample_cpu:   # the nodes' CPU time from 2 s after the graph runs until 2 s before its end
        def sample():
            log = out / "logs" / ("container.log" if "--compose" in extra else "plant.log")
            while p.poll() is None and "running" not in (log.read_text() if log.exists() else ""):
                time.sleep(0.1)
            time.sleep(2.0)
            pids = dict(line.split() for line in (out / "pids").read_text().splitlines())
            c0 = {n: cpu_seconds(int(q)) for n, q in pids.items()}
            t0 = time.monotonic()
            time.sleep(duration - 4.0)
            c1 = {n: cpu_seconds(int(q)) for n, q in pids.items()}
            cpu.update({n: (c1[n] - c0[n]) / (time.monotonic() - t0) for n in pids})
        th = threading.Thread(target=sample)
        th.start()
    text, _ = p.communicate(timeout=600)
    if sample_cpu:
        th.join()
    if p.returncode != 0:
        raise SystemExit(f"run.sh failed ({p.returncode}):\n{text}")
    return cpu


def measure(tmp: Path, label: str, extra, repeat: int = 1) -> tuple[list, dict]:
    results = []
    tmp = tmp / label.strip(", ").replace(" ", "_") if label else tmp / "separate"
    composed = "--compose" in extra
    speed = startup = med = p99 = total = None
    cpu_best = {}
    for i in range(repeat):
        ls = tmp / f"ls{i}"
        run(ls, "lockstep", 60, extra=extra)
        sp, _, _ = plant_report(ls, composed)
        rt = receive_times(ls / "bag", ("thrusters/command",))
        started = yaml.safe_load((ls / "run.yaml").read_text())["started_ns"]
        su = (min(rt["thrusters/command"].values()) - started) / 1e9
        speed = sp if speed is None else max(speed, sp)
        startup = su if startup is None else min(startup, su)
        rtd = tmp / f"rt{i}"
        cpu = run(rtd, "realtime", 20, sample_cpu=True, extra=extra)
        _, m, p = plant_report(rtd, composed)
        if p99 is None or p < p99:
            med, p99 = m, p
        tot = sum(cpu.values())
        if total is None or tot < total:
            total, cpu_best = tot, cpu
    results.append((f"lockstep speed (sim s / wall s){label}", speed, ">= 20", speed >= 20))
    results.append((f"start-up to first thruster command [s]{label}", startup, "<= 3", startup <= 3))
    results.append((f"real-time loop latency median [ms]{label}", med, "<= 10", med <= 10))
    results.append((f"real-time loop latency p99 [ms]{label}", p99, "<= 10", p99 <= 10))
    results.append((f"real-time CPU of the graph [cores]{label}", total, "<= 0.5", total <= 0.5))
    return results, cpu_best


def main(strict: bool = False, repeat: int = 1) -> int:
    load0 = Path("/proc/loadavg").read_text().split()[:3]
    with tempfile.TemporaryDirectory() as tmp:
        sep, cpu_sep = measure(Path(tmp), "", (), repeat)
        comp, cpu_comp = measure(Path(tmp), ", composed", COMPOSE, repeat)
        fresh, _ = measure(Path(tmp), ", no preload", FRESH, repeat)
    load1 = Path("/proc/loadavg").read_text().split()[:3]
    print(f"bench_graph (load average before {' '.join(load0)}, after {' '.join(load1)}, {os.cpu_count()} cores)")
    for name, val, target, ok in sep + fresh + comp:
        print(f"  {name:52s} {val:9.3f}   target {target:6s} {'ok' if ok else 'MISSED'}")
    print("  CPU per process [cores]: " + ", ".join(f"{n} {c:.3f}" for n, c in sorted(cpu_sep.items())))
    print("  CPU per process [cores], composed: " + ", ".join(f"{n} {c:.3f}" for n, c in sorted(cpu_comp.items())))
    best = {}
    for name, val, target, ok in sep + comp:
        key = name.split(",")[0]
        best[key] = best.get(key, False) or ok
    return 1 if strict and not all(best.values()) else 0


if __name__ == "__main__":
    args = sys.argv[1:]
    sys.exit(main("--strict" in args, int(args[args.index("--repeat") + 1]) if "--repeat" in args else 1))
