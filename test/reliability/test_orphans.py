"""No orphans when the launcher's own caller dies: run.sh started with ROV_DP_EXIT_WITH_PARENT by a process that
is then SIGKILLed ends the run as on Ctrl-C — every node, the forked ones and the preload server included."""
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (exited, not yet reaped by its parent) counts as gone
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_run_sh_ends_everything_when_its_caller_is_killed(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, ROV_DP_EXIT_WITH_PARENT="1")
    env.pop("RMW_IMPLEMENTATION", None)
    # the caller: a Python process that starts run.sh, prints its pid and sleeps (it will be SIGKILLed)
    caller_code = ("import subprocess, sys, time; "
                   f"p = subprocess.Popen([{str(ROOT / 'launch_scripts' / 'run.sh')!r}, '--mode', 'realtime', "
                   f"'--duration', '120', '--out', {str(out)!r}], stdout=subprocess.DEVNULL, "
                   "stderr=subprocess.DEVNULL); print(p.pid, flush=True); time.sleep(600)")
    caller = subprocess.Popen([sys.executable, "-c", caller_code], env=env, stdout=subprocess.PIPE, text=True,
                              start_new_session=True)
    try:
        run_sh = int(caller.stdout.readline())
        end = time.monotonic() + 180
        plant_log = out / "logs" / "plant.log"
        while time.monotonic() < end and not (plant_log.exists() and "graph connected" in plant_log.read_text()):
            time.sleep(0.2)
        assert "graph connected" in plant_log.read_text(), "the graph did not start"
        clients = [int(line.split()[1]) for line in (out / "pids").read_text().splitlines()]
        forked = [int(p) for p in re.findall(r": pid (\d+) ", (out / "logs" / "preload.log").read_text())]
        assert len(forked) == 7, "the nodes were not forked by the preload server"
        caller.kill()
        caller.wait(timeout=10)
        end = time.monotonic() + 60
        everything = [run_sh, *clients, *forked]
        while time.monotonic() < end and any(_alive(p) for p in everything):
            time.sleep(0.2)
        left = [p for p in everything if _alive(p)]
        assert not left, f"still running after the caller died: {left}"
        assert "interrupted" in (out / "run.yaml").read_text()
    finally:
        try:
            os.killpg(caller.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
