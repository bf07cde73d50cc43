"""Sweeps as independent tasks, on this machine (rayon) or on a Ray cluster.

A task is a plain dict (it pickles to any worker):

- ``{"task": "run", "spec": PATH, "scenario": PATH | dict | None, "seed": N,
  "duration": S, "wr_scale": K, "feedforward": "model" | "table-i",
  "options": {"controller": ..., "weights": PATH, ...}}``: one closed-loop run
  (a seed of ``asv compare``, a scenario of ``--suite``, a scale of
  ``--effort-sweep``); its result is ``simulate``'s report without the arrays.
- ``{"task": "dataset", "spec": PATH, "scenario": ..., "config": PATH,
  "index": I, "out": DIR}``: run ``I`` of an ``asv dataset`` recipe, its
  recording written into ``DIR``; the result is its manifest entry.
- ``{"task": "diagnose", "model": PATH, "recording": PATH, "heldout": PATH}``:
  one ``asv diagnose``; the result is its report.

Paths must be readable where the task runs (a shared file system, or the
same checkout on every node). A task's result does not depend on where it
runs or alongside what: the two backends give the same results bit for bit.
"""

from __future__ import annotations

import json
from typing import Any, Dict, Iterable, List, Optional

from . import _native


def run_task(task: Dict[str, Any]) -> Dict[str, Any]:
    """Runs one task here (GIL released) and returns its result."""
    return json.loads(_native.run_task_json(json.dumps(task)))


def sweep(
    tasks: Iterable[Dict[str, Any]],
    backend: str = "local",
    threads: Optional[int] = None,
    address: Optional[str] = None,
    num_cpus_per_task: float = 1,
) -> List[Dict[str, Any]]:
    """Runs independent tasks and returns their results in order.

    ``backend="local"``: on this machine's threads (rayon; ``threads``, default
    all cores). ``backend="ray"``: one Ray task each, on the cluster Ray is
    connected to; when Ray is not initialised yet, ``ray.init(address=address)``
    connects (``address="auto"`` or ``"ray://head:10001"`` for a cluster; None
    starts a local Ray). Every worker needs this package installed.
    """
    tasks = list(tasks)
    texts = [json.dumps(t) for t in tasks]
    if backend == "local":
        return [json.loads(r) for r in _native.run_tasks_json(texts, threads)]
    if backend == "ray":
        import ray

        if not ray.is_initialized():
            ray.init(address=address)
        remote = ray.remote(num_cpus=num_cpus_per_task)(_run_task_text)
        return [json.loads(r) for r in ray.get([remote.remote(t) for t in texts])]
    raise ValueError(f"unknown backend `{backend}`; expected `local` or `ray`")


def _run_task_text(text: str) -> str:
    # Imported on the worker.
    from asv_nmpc import _native as native

    return native.run_task_json(text)


def seed_tasks(
    spec: str,
    seeds: Iterable[int],
    controllers: Iterable[str] = ("nominal",),
    scenario: Any = None,
    weights: Optional[str] = None,
    duration: Optional[float] = None,
    wr_scales: Iterable[float] = (1.0,),
) -> List[Dict[str, Any]]:
    """The run tasks of a comparison: every controller on every seed at every
    W_R scale (``asv compare``'s grid; several scales make an effort sweep)."""
    out = []
    for k in wr_scales:
        for c in controllers:
            for s in seeds:
                options: Dict[str, Any] = {"controller": c}
                if weights is not None:
                    options["weights"] = str(weights)
                task: Dict[str, Any] = {"task": "run", "spec": str(spec), "seed": int(s), "options": options}
                if scenario is not None:
                    task["scenario"] = scenario if isinstance(scenario, dict) else str(scenario)
                if duration is not None:
                    task["duration"] = float(duration)
                if k != 1.0:
                    task["wr_scale"] = float(k)
                out.append(task)
    return out


def dataset_tasks(spec: str, out: str, runs: int, config: Optional[str] = None, scenario: Any = None):
    """The tasks of an ``asv dataset`` recipe's first ``runs`` runs."""
    base: Dict[str, Any] = {"task": "dataset", "spec": str(spec), "out": str(out)}
    if config is not None:
        base["config"] = str(config)
    if scenario is not None:
        base["scenario"] = scenario if isinstance(scenario, dict) else str(scenario)
    return [dict(base, index=i) for i in range(runs)]
