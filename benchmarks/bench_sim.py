"""How fast does ``obstaware simulate paper-right`` run, and where does the time go?

Times the whole paper-right run (participant A, belt on; control at 500 Hz, both lasers
every 30 ms, the Obstacle Warning Module on every scan cycle) and prints its real-time
factor (simulated seconds per wall-clock second, one core).

Baselines measured in the same process, on the same simulated duration:

* ``no warning module``: the same loop with the module replaced by one that returns an
  empty alert (the lasers still scan). The ratio full / baseline is the share of the
  run the warning pipeline (grid, DBSCAN, hulls, Algorithm 1) costs.
* ``0.1 deg lasers``: the full run at the microScan3's finest resolution (2751 beams
  per scan instead of the default 551).

It also prints the split of the full run's wall time per simulated second (what each
part costs at real time; at the issue's 20x the budget is 50 ms): the Collaborative
Carrying Module's steps, the Obstacle Warning Module's updates, and the simulation's
own rest (the lasers, then the world, the operator, the contacts and the log).

The configurations run interleaved ``--repeat`` times and each keeps its best wall time
(the machine may be shared). Usage::

    python benchmarks/bench_sim.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

from obstaware.sim.runner import Simulation
from obstaware.sim.scenario import Scenario, load_scenario
from obstaware.warning.alert import Alert


class NullModule:
    """A warning module that sees nothing (the baseline without the perception cost)."""

    def update(self, scans: Any, base_pose: Any, stamp: float) -> Alert:
        return Alert(stamp=stamp)


def _scenario(resolution: float | None = None, duration: float | None = None) -> Scenario:
    d = load_scenario("paper-right").model_dump()
    if resolution is not None:
        d["lidar"]["resolution_deg"] = resolution
    if duration is not None:
        d["run"]["max_duration"] = duration
        d["run"]["stop_on_collision"] = False
    return Scenario(**d)


def _time(sim: Simulation) -> tuple[float, dict[str, Any], dict[str, Any]]:
    t0 = time.perf_counter()
    r = sim.run()
    return time.perf_counter() - t0, r.timing, r.summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average before: {load:.2f}")
    # The configurations run interleaved, round after round, and each keeps its best
    # round, so a change in the machine's load hits all of them alike.
    full = Simulation(_scenario()).run()
    sim_s = full.timing["simulated_s"]
    makers = {
        "full": lambda: Simulation(_scenario()),
        "baseline": lambda: Simulation(_scenario(duration=sim_s), module=NullModule()),
        "hires": lambda: Simulation(_scenario(resolution=0.1)),
    }
    best: dict[str, tuple[float, dict[str, Any], dict[str, Any]]] = {}
    for _ in range(args.repeat):
        for name, make in makers.items():
            res = _time(make())
            if name not in best or res[0] < best[name][0]:
                best[name] = res
    # real-time factor of each configuration: simulated seconds per wall second
    rt = {k: v[1]["simulated_s"] / v[0] for k, v in best.items()}
    wall, timing, summary = best["full"]
    print(f"paper-right, participant A: {timing['simulated_s']:.2f} s simulated in {wall:.2f} s -> "
          f"{rt['full']:.1f}x real time (goal: {summary['reached_goal']}, collisions: {summary['collisions']})")
    print(f"  {timing['control_cycles']} control cycles, {timing['scans']} scans, "
          f"{timing['warning_cycles']} warning cycles")
    for stage, secs in timing["stages_s"].items():
        print(f"  {stage:20s} {secs:6.3f} s  {100 * secs / timing['wall_time_s']:5.1f} %")
    for name, ms in timing["per_call_ms"].items():
        print(f"  per {name:15s} {ms:7.3f} ms")
    st, sim_s = timing["stages_s"], timing["simulated_s"]
    per_s = {  # wall time per simulated second [ms]
        "carrier steps": 1e3 * st["carrier"] / sim_s,
        "warning-module updates": 1e3 * st["warning_module"] / sim_s,
        "simulation (own rest)": 1e3 * (st["lidar"] + st["world_operator_log"]) / sim_s,
    }
    print("per simulated second (budget at 20x: 50 ms):")
    for name, ms in per_s.items():
        print(f"  {name:24s} {ms:6.1f} ms")
    print(f"    of which lasers         {1e3 * st['lidar'] / sim_s:6.1f} ms")
    print(f"    world, operator, log    {1e3 * st['world_operator_log'] / sim_s:6.1f} ms")
    print(f"  {'total':24s} {sum(per_s.values()):6.1f} ms")
    print(f"baseline without the warning module: {rt['baseline']:.1f}x real time; "
          f"full / baseline wall time per simulated second = {rt['baseline'] / rt['full']:.2f}")
    s1 = best["hires"][2]
    print(f"0.1 deg lasers (2751 beams): {rt['hires']:.1f}x real time "
          f"(goal: {s1['reached_goal']}, collisions: {s1['collisions']}); "
          f"full-resolution / default wall time per simulated second = {rt['full'] / rt['hires']:.2f}")
    print(f"target: >= 20x real time; measured {rt['full']:.1f}x")


if __name__ == "__main__":
    main()
