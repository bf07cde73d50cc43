"""The GIL is released during long work; sweeps give the same results on rayon and Ray."""

import threading
import time


import asv_nmpc as a
from conftest import ROOT, require


def test_gil_released_during_simulate():
    spec = a.Spec.load(ROOT / "asv.toml")
    # One long call: 6000 steps of the MLP controller (about 0.1 ms each here,
    # so well over 0.2 s), long enough that a held GIL would show as one gap.
    sc = a.Scenario.from_dict({"simulation": {"duration": 600.0, "convergence_time": 1.0}})
    done = threading.Event()
    out = {}

    def work():
        # A controller stays on the thread that made it (pyo3 refuses others).
        try:
            c = a.Controller(spec, "pretrained", weights=str(ROOT / "weights/paper.safetensors"))
            t0 = time.perf_counter()
            out["r"] = a.simulate(sc, c, seed=1)
            out["seconds"] = time.perf_counter() - t0
        finally:
            done.set()

    th = threading.Thread(target=work)
    ticks, gap = 0, 0.0
    th.start()
    last = time.perf_counter()
    while not done.wait(0.001):
        now = time.perf_counter()
        gap = max(gap, now - last)
        last = now
        ticks += 1
    th.join()
    # Held, the GIL would stop this loop (a tick every millisecond) for the
    # whole run (>= 0.2 s of steps); released, the loop keeps ticking.
    assert out["seconds"] > 0.2, out["seconds"]
    assert ticks > 20 and gap < 0.5 * out["seconds"], (ticks, gap, out["seconds"])


def strip_timing(results):
    keys = ("step_time_median_us", "step_time_p99_us", "step_time_max_us", "deadline_misses")
    return [{k: v for k, v in r.items() if k not in keys} for r in results]


def test_sweep_on_ray_equals_local(short_scenario):
    ray = require("ray")
    tasks = a.seed_tasks(str(ROOT / "specs/nominal.toml"), seeds=[1, 2], controllers=["nominal", "observer"],
                         scenario=str(short_scenario), duration=2.0)
    local = a.sweep(tasks, backend="local", threads=2)
    assert [r["seed"] for r in local] == [1, 2, 1, 2]
    assert local[0]["metrics"] != local[1]["metrics"]
    one = a.run_task(tasks[3])
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        remote = a.sweep(tasks, backend="ray")
    finally:
        ray.shutdown()
    assert strip_timing(remote) == strip_timing(local)
    assert strip_timing([one]) == strip_timing(local[3:])
