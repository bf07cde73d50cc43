"""asv_nmpc: the code-generated NMPC of autonomous surface vessels from Python.

Everything runs the Rust libraries the ``asv`` command runs (this package is a
thin layer over them, ``asv_nmpc._native``): specs and the solver cache, the
controllers, the simulator and the closed loop of ``asv track``, recordings,
``asv diagnose``, the training pairs of ``asv train`` and residual weights files.
Arrays are NumPy float64; every error is an exception with the library's
message (``AsvError``; ``ValueError`` for a wrong shape or a non-finite value,
``TypeError`` for a wrong dtype).
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._native import (  # noqa: F401  (re-exported)
    NX,
    AsvError,
    Controller,
    Scenario,
    Simulator,
    Spec,
    reference_window,
)
from .sweep import dataset_tasks, run_task, seed_tasks, sweep  # noqa: F401
from .env import TrackingEnv  # noqa: F401

PathLike = Union[str, "os.PathLike[str]"]

__all__ = [
    "NX",
    "AsvError",
    "Controller",
    "Scenario",
    "Simulator",
    "Spec",
    "TrackingEnv",
    "dataset_tasks",
    "diagnose",
    "load_weights",
    "read_recording",
    "reference_window",
    "run_task",
    "save_weights",
    "seed_tasks",
    "simulate",
    "sweep",
    "training_pairs",
    "write_recording",
]


def simulate(
    scenario: Scenario,
    controller: Controller,
    seed: Optional[int] = None,
    duration: Optional[float] = None,
    feedforward: Optional[str] = None,
) -> Dict[str, Any]:
    """The closed loop of ``asv track`` (``closed_loop::run``).

    Runs ``controller`` against the simulator of ``scenario`` (its seed and
    duration replaced when given) along the scenario's path, with the
    reference inputs ``asv track`` picks (``"table-i"`` for the controllers
    that run the network, ``"model"`` otherwise) unless ``feedforward`` names
    one. The GIL is released while it runs.

    Returns a dict: ``metrics`` (as ``asv track --json``'s), ``fallbacks``,
    ``step_time_median_us``, ``step_time_p99_us``, ``step_time_max_us``,
    ``deadline_misses``, ``online`` (what online learning did, or None),
    ``controller`` (its name) and the arrays ``t`` (n,), ``states`` (n, 6: the
    true state), ``reference`` (n, 6), ``commands`` (n, nu) and ``measured``
    (n, 6: what the controller saw).
    """
    report, arrays = _native.simulate_json(scenario, controller, seed, duration, feedforward)
    out = json.loads(report)
    for name, a in zip(("t", "states", "reference", "commands", "measured"), arrays):
        out[name] = a
    return out


def read_recording(path: PathLike) -> Dict[str, Any]:
    """Reads a recording CSV (``t,x,y,psi,u,v,r,f1..fK``) strictly, as ``asv``
    does: ``{"t": (n,), "states": (n, 6), "commands": (n, K), "dt": float}``."""
    t, states, commands, dt = _native.read_recording(os.fspath(path))
    return {"t": t, "states": states, "commands": commands, "dt": dt}


def write_recording(
    path: PathLike,
    t: Any,
    states: Optional[Any] = None,
    commands: Optional[Any] = None,
) -> None:
    """Writes a recording ``asv`` reads, from ``t`` (n,), ``states`` (n, 6) and
    ``commands`` (n, K), or from one dict as ``read_recording`` and
    ``simulate`` return it (``simulate``'s ``measured`` states are what a
    vessel's log holds). The checks of ``asv``'s reader run first."""
    if isinstance(t, dict):
        rec = t
        t = rec["t"]
        states = rec["measured"] if "measured" in rec else rec["states"]
        commands = rec["commands"]
    _native.write_recording(os.fspath(path), t, states, commands)


def training_pairs(
    spec: Spec,
    recordings: Iterable[PathLike],
    actuator_lag: Optional[float] = None,
    return_groups: bool = False,
):
    """The training pairs of ``asv train`` (eq. 17-19) for the spec's residual.

    ``X`` (pairs, inputs): the history windows h_{k-1}; ``Y`` (pairs, outputs):
    the residual accelerations eps_{k-1} the network is trained on, for any
    framework. ``actuator_lag`` is ``[train] actuator_lag`` (s). With
    ``return_groups`` also each pair's recording index (for a split by run).
    """
    x, y, groups = _native.training_pairs(spec, [os.fspath(p) for p in recordings], actuator_lag)
    return (x, y, groups) if return_groups else (x, y)


def save_weights(
    path: PathLike,
    state_dict: Dict[str, Any],
    spec: Optional[Spec] = None,
    metadata: Optional[Dict[str, Any]] = None,
    precision: str = "f32",
) -> None:
    """Writes a residual weights file (safetensors) ``asv`` loads.

    ``state_dict``: a PyTorch ``nn.Sequential`` state dict (Linear layers at
    0, 2, 4, ... with Tanh between: ``0.weight`` (out, in), ``0.bias``, ...) or
    the same names with NumPy arrays; optional ``input_mean``, ``input_std``
    and ``output_scale``. The spec's ``[residual]`` layout becomes the
    metadata (``metadata`` adds keys; without a spec it must hold
    ``features``, ``history``, ``dt`` and ``outputs``). The Rust loader's
    checks (names, shapes, finite values, the spec's window and masked
    columns) run before anything is written.
    """
    _native.save_weights_arrays(os.fspath(path), dict(state_dict), spec, metadata, precision)


def load_weights(path: PathLike, spec: Optional[Spec] = None, torch: bool = False):
    """Reads a weights file with the Rust loader (checked against ``spec``
    when given). Returns ``(state_dict, metadata)``: float64 NumPy arrays under
    PyTorch's names (``torch=True``: ``torch.Tensor``s, for
    ``nn.Sequential.load_state_dict``; the scaling tensors are included when
    the file has them) and the metadata strings."""
    state, meta = _native.load_weights_arrays(os.fspath(path), spec)
    if torch:
        import torch as _torch

        state = {k: _torch.from_numpy(v) for k, v in state.items()}
    return state, meta


def diagnose(model: PathLike, recording: PathLike, heldout: Optional[PathLike] = None) -> Dict[str, Any]:
    """``asv diagnose``'s analysis of ``recording`` against the model (a spec
    file), scored on ``heldout`` when given: the report of ``diagnosis.json``
    as a dict, with the patched model's TOML under ``patched_source`` when
    there is something to patch. The GIL is released while it runs."""
    h = None if heldout is None else os.fspath(heldout)
    return json.loads(_native.diagnose_json(os.fspath(model), os.fspath(recording), h))
