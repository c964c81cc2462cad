#!/usr/bin/python3
"""Streaming from Python against the same loop in C++, measured in one run.

    PYTHONPATH=build/python /usr/bin/python3 tools/bench/stream_bench.py [--scenario S] [--ticks N]

Each round runs build/bench/stream_bench (C++: SimulatedFrames, in memory) and then the same
loop through codiff.World: step, and read every agent's x, y, z and intensity (a sum over each
view). Both time the loop alone, not the simulation's start. Rounds alternate so that both see
the same machine; prints ticks/s of each, their ratio per round and over all rounds, and checks
that both read the same points (equal checksums up to float rounding)."""
import argparse
import os
import subprocess
import sys
import time

import numpy as np

import codiff

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def cpp_round(binary, scenario, seed, ticks):
    out = subprocess.run([binary, scenario, "--seed", str(seed), "--ticks", str(ticks)],
                         check=True, capture_output=True, text=True).stdout.split()
    fields = dict(zip(out[0::2], out[1::2]))
    return int(fields["ticks"]), float(fields["seconds"]), float(fields["checksum"])


def python_round(scenario, seed, ticks):
    with codiff.World(scenario, seed=seed, overrides={"frames": ticks}) as world:
        checksum, done = 0.0, 0
        start = time.perf_counter()
        for tick in world:
            for agent in tick.agents:
                checksum += float(agent.x.sum(dtype=np.float64) + agent.y.sum(dtype=np.float64) +
                                  agent.z.sum(dtype=np.float64) +
                                  agent.intensity.sum(dtype=np.float64))
            done += 1
        return done, time.perf_counter() - start, checksum


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default=os.path.join(ROOT, "scenarios/intersection.yaml"))
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--ticks", type=int, default=30)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--binary", default=os.path.join(ROOT, "build/bench/stream_bench"))
    args = parser.parse_args()
    print(f"stream_bench: {args.scenario}, seed {args.seed}, {args.ticks} ticks, "
          f"{args.rounds} rounds (C++ then Python each)")
    print(f"{'round':>5} {'C++ ticks/s':>12} {'Python ticks/s':>15} {'Python / C++':>13}")
    cpp_total = py_total = 0.0
    for r in range(args.rounds):
        n, cpp_s, cpp_sum = cpp_round(args.binary, args.scenario, args.seed, args.ticks)
        m, py_s, py_sum = python_round(args.scenario, args.seed, args.ticks)
        if n != m or abs(cpp_sum - py_sum) > 1e-6 * max(1.0, abs(cpp_sum)):
            sys.exit(f"stream_bench: C++ and Python read different points: {n} ticks sum "
                     f"{cpp_sum:.6e}, {m} ticks sum {py_sum:.6e}")
        cpp_total += cpp_s
        py_total += py_s
        print(f"{r:>5} {n / cpp_s:>12.2f} {m / py_s:>15.2f} {cpp_s / py_s:>13.3f}")
    print(f"{'all':>5} {args.rounds * args.ticks / cpp_total:>12.2f} "
          f"{args.rounds * args.ticks / py_total:>15.2f} {cpp_total / py_total:>13.3f}")


if __name__ == "__main__":
    main()
