"""The Python controller and closed loop against `asv track`, bit for bit."""

import json

import numpy as np
import pytest

import asv_nmpc as a
from conftest import ROOT

CASES = [
    # (spec, controller, weights): the plain MPC and the MLP residual.
    ("specs/nominal.toml", "nominal", None),
    ("asv.toml", "pretrained", "weights/paper.safetensors"),
]


def track(asv, tmp_path, spec, kind, weights, scenario, seed, dump=False):
    out, js = tmp_path / "track", tmp_path / "track.json"
    args = ["track", "--spec", spec, "--controller", kind, "--scenario", scenario, "--seed", seed,
            "--out", out, "--json", js, "--quiet"]
    if weights:
        args += ["--weights", weights]
    if dump:
        args += ["--dump", tmp_path / "dump", "--dump-all"]
    asv(*args)
    return json.loads(js.read_text()), a.read_recording(out / "track.csv")


@pytest.mark.parametrize("spec,kind,weights", CASES)
def test_step_equals_rust_step(asv, tmp_path, short_scenario, spec, kind, weights):
    # asv track writes each step's measured state, references and command;
    # the Python controller, stepped on the same inputs, gives the same commands.
    _, rec = track(asv, tmp_path, spec, kind, weights, short_scenario, 3, dump=True)
    extra = {"weights": str(ROOT / weights)} if weights else {}
    c = a.Controller(a.Spec.load(ROOT / spec), kind, **extra)
    c.reset(rec["states"][0])
    n = len(rec["t"])
    assert n == 40
    for k in range(n):
        inst = json.loads((tmp_path / "dump" / f"step_{k:05d}.json").read_text())
        assert np.array_equal(np.array(inst["q0"]), rec["states"][k])
        f = c.step(rec["states"][k], np.array(inst["reference"]["states"]), np.array(inst["reference"]["inputs"]))
        assert f.tobytes() == rec["commands"][k].tobytes(), f"step {k}: {f} != {rec['commands'][k]}"
    assert c.steps == n and c.status()["fallbacks"] == 0


@pytest.mark.parametrize("spec,kind,weights", CASES + [("specs/nominal.toml", "observer", None)])
def test_simulate_equals_asv_track(asv, tmp_path, short_scenario, spec, kind, weights):
    report, rec = track(asv, tmp_path, spec, kind, weights, short_scenario, 5)
    extra = {"weights": str(ROOT / weights)} if weights else {}
    c = a.Controller(a.Spec.load(ROOT / spec), kind, **extra)
    r = a.simulate(a.Scenario.load(short_scenario), c, seed=5)
    assert r["metrics"] == report["metrics"]
    assert r["fallbacks"] == report["fallbacks"]
    assert r["commands"].tobytes() == rec["commands"].tobytes()
    assert r["measured"].tobytes() == rec["states"].tobytes()
    assert r["metrics"]["samples"] > 0 and r["metrics"]["mean_distance_error"] > 0


def test_online_both_modes():
    # Online learning runs step-locked (reproducible) and in its own thread.
    spec = a.Spec.load(ROOT / "asv.toml")
    w = str(ROOT / "weights/paper.safetensors")
    sc = a.Scenario.from_dict({"simulation": {"duration": 3.0, "convergence_time": 1.0}})
    runs = []
    for learner in ("step-locked", "step-locked", "thread"):
        c = a.Controller(spec, "online", weights=w, learner=learner)
        runs.append(a.simulate(sc, c, seed=2))
    assert runs[0]["commands"].tobytes() == runs[1]["commands"].tobytes()
    assert runs[0]["online"]["learner"]["pairs"] > 0
    assert runs[2]["online"]["thread"] is not None and runs[2]["online"]["link"]["samples_sent"] > 0


def test_gym_env_with_controller_equals_simulate():
    # A user's loop over the environment with the Python controller is the
    # closed loop of `simulate` (Table I feedforward along the path).
    spec = a.Spec.load(ROOT / "specs/nominal.toml")
    sc = a.Scenario.from_dict({"simulation": {"duration": 2.0, "convergence_time": 1.0}})
    ref = a.simulate(sc, a.Controller(spec, "nominal"), seed=4, feedforward="table-i")
    env = a.TrackingEnv(sc)
    obs, info = env.reset(seed=4)
    c = a.Controller(spec, "nominal")
    c.reset(info["state"])
    commands, truncated = [], False
    while not truncated:
        # The loop's time is the step count times dt (not a running sum).
        x_ref, u_ref = a.reference_window(spec, sc, len(commands) * spec.dt)
        f = c.step(obs[:6], x_ref, u_ref)
        commands.append(f)
        obs, reward, terminated, truncated, info = env.step(f)
        assert reward <= 0 and not terminated
    assert np.array(commands).tobytes() == ref["commands"].tobytes()
