"""A controller step from Python against the Rust step, with the MLP, in one run.

    python python/bench/step.py [--steps 1000] [--rounds 3] [--asv target/release/asv]

Each round runs, one after the other on the same machine:

- ``asv bench --spec asv.toml --steps N``: the Rust closed loop of the paper's
  scenario (seed 1) with the generated solver (active-set QP) and the shipped
  weights; its median step (``median_us`` of the generated active-set run,
  timed inside Rust around the controller's step);
- the same loop from Python: ``Controller(spec, "pretrained",
  weights="weights/paper.safetensors", compensation=False)`` (the solver
  ``asv bench`` times, without the delay/lag wrapper, which is a pass-through
  for asv.toml) stepped on ``Simulator`` measurements along the path, each
  ``c.step(x, x_ref, u_ref)`` timed with ``time.perf_counter_ns`` around the
  Python call (argument checks, the step, the returned array); the
  references are made before the timed loop. The controller's own timer
  (``last_step_us``, inside Rust) is reported beside it, and the default
  controller (with the delay/lag wrapper) once more.

It prints each round's medians and, last, the medians over rounds and the ratio
of the Python call's median to ``asv bench``'s (the target: at most 1.5).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import asv_nmpc as a

ROOT = pathlib.Path(__file__).resolve().parents[2]


def rust_median(asv: str, steps: int) -> float:
    with tempfile.TemporaryDirectory() as d:
        js = pathlib.Path(d) / "bench.json"
        subprocess.run([asv, "bench", "--spec", "asv.toml", "--steps", str(steps), "--json", str(js), "--quiet"],
                       cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        runs = json.loads(js.read_text())["runs"]
    (run,) = [r for r in runs if r["solver"] == "generated" and r["qp"] == "active_set" and r["residual"]]
    assert run["fallbacks"] == 0 and run["weights"], run
    return float(run["median_us"])


def python_medians(spec, steps: int, compensation: bool):
    """(median of the Python call, median of the controller's own timer), us."""
    sc = a.Scenario.paper()
    c = a.Controller(spec, "pretrained", weights=str(ROOT / "weights/paper.safetensors"), compensation=compensation)
    sim = a.Simulator(sc, 1)
    refs = [a.reference_window(spec, sc, k * spec.dt) for k in range(steps)]
    c.reset(sim.measure())
    calls, inner = np.empty(steps), np.empty(steps)
    clock = time.perf_counter_ns
    for k in range(steps):
        x = sim.measure()
        x_ref, u_ref = refs[k]
        t0 = clock()
        f = c.step(x, x_ref, u_ref)
        t1 = clock()
        calls[k] = (t1 - t0) / 1e3
        inner[k] = c.last_step_us
        sim.step(f)
    assert c.status()["fallbacks"] == 0
    return float(np.median(calls)), float(np.median(inner))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--asv", default=str(ROOT / "target/release/asv"))
    args = p.parse_args()
    spec = a.Spec.load(ROOT / "asv.toml")
    if not spec.compiled_in:
        print("asv.toml's generated solver is not compiled into this package", file=sys.stderr)
        return 1
    rows = []
    for i in range(args.rounds):
        rust = rust_median(args.asv, args.steps)
        call, inner = python_medians(spec, args.steps, compensation=False)
        wrapped, _ = python_medians(spec, args.steps, compensation=True)
        rows.append((rust, call, inner, wrapped))
        print(f"round {i + 1}: asv bench {rust:.1f} us; Python call {call:.1f} us (inside Rust {inner:.1f} us), "
              f"ratio {call / rust:.3f}; with the delay/lag wrapper {wrapped:.1f} us")
    rust, call, inner, wrapped = (statistics.median(col) for col in zip(*rows))
    print(f"median over {args.rounds} rounds of {args.steps} steps: asv bench {rust:.1f} us, "
          f"Python call {call:.1f} us (inside Rust {inner:.1f} us; with the wrapper {wrapped:.1f} us)")
    print(f"Python step / Rust step: {call / rust:.3f}x (target: at most 1.5x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
