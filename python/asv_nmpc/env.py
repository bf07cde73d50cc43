"""A Gymnasium-style environment over the simulator, for your own controller or policy.

``TrackingEnv(scenario)`` follows the scenario's sinusoid: ``reset(seed)``
starts the vessel at the scenario's start offset and returns
``(observation, info)``; ``step(action)`` applies the thrust (one number per
thruster, N) for one period and returns ``(observation, reward, terminated,
truncated, info)``. The observation is the measured state and the reference
state at the same time, 12 numbers: ``[x, y, psi, u, v, r, x_ref, y_ref,
psi_ref, u_ref, v_ref, r_ref]``. The reward is minus the distance error
(m) after the step. The episode is truncated at the scenario's duration and
never terminates early. ``gymnasium`` is not required; wrap it with
``gymnasium.Env`` if a library asks for one.
"""

from __future__ import annotations

import math
from typing import Any, Dict, Optional, Tuple

import numpy as np

from ._native import Scenario, Simulator


class TrackingEnv:
    """Path following on the simulator of ``scenario`` (default: the paper's)."""

    metadata: Dict[str, Any] = {"render_modes": []}

    def __init__(self, scenario: Optional[Scenario] = None, max_thrust: Optional[float] = None):
        self.scenario = scenario if scenario is not None else Scenario.paper()
        self.nu = self.scenario.nu
        self.dt = self.scenario.dt
        # Actions are clipped to +-max_thrust when given (the spec's bounds, say).
        self.max_thrust = max_thrust
        self._sim: Optional[Simulator] = None
        self._obs: Optional[np.ndarray] = None

    def _observe(self) -> np.ndarray:
        assert self._sim is not None
        measured = self._sim.measure()
        ref = self._sim.reference(self._sim.time)
        return np.concatenate([measured, ref])

    def reset(self, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None) -> Tuple[np.ndarray, Dict[str, Any]]:
        """Starts a new episode (``seed`` replaces the scenario's disturbance seed)."""
        self._sim = Simulator(self.scenario, seed)
        self._obs = self._observe()
        return self._obs, {"time": self._sim.time, "state": self._sim.state()}

    def step(self, action) -> Tuple[np.ndarray, float, bool, bool, Dict[str, Any]]:
        """Applies ``action`` (nu thrusts, N) for one period."""
        if self._sim is None:
            raise RuntimeError("call reset() before step()")
        f = np.ascontiguousarray(action, dtype=np.float64).reshape(-1)
        if self.max_thrust is not None:
            f = np.clip(f, -self.max_thrust, self.max_thrust)
        self._sim.step(f)
        t = self._sim.time
        state = self._sim.state()
        ref = self._sim.reference(t)
        distance = math.hypot(state[0] - ref[0], state[1] - ref[1])
        self._obs = self._observe()
        truncated = t >= self._sim.duration - 1e-9
        return self._obs, -distance, False, truncated, {"time": t, "state": state, "distance_error": distance}
