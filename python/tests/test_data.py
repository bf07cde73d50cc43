"""Recordings, training pairs, weights files and diagnosis."""

import numpy as np
import pytest

import asv_nmpc as a
from conftest import ROOT, SHORT


def test_recording_round_trip(tmp_path):
    spec = a.Spec.load(ROOT / "specs/nominal.toml")
    r = a.simulate(a.Scenario.from_dict(SHORT), a.Controller(spec, "nominal"), seed=1)
    a.write_recording(tmp_path / "r.csv", r)
    back = a.read_recording(tmp_path / "r.csv")
    assert back["states"].tobytes() == r["measured"].tobytes()
    assert back["commands"].tobytes() == r["commands"].tobytes()
    assert back["dt"] == pytest.approx(0.1)


def test_training_pairs_are_the_windows_of_eq_17(tmp_path):
    spec = a.Spec.load(ROOT / "asv.toml")
    features, history, dt, hidden, outputs, newest = spec.residual
    r = a.simulate(a.Scenario.from_dict(SHORT), a.Controller(spec, "nominal"), seed=1)
    a.write_recording(tmp_path / "r.csv", r)
    x, y, groups = a.training_pairs(spec, [tmp_path / "r.csv"] * 2, return_groups=True)
    nf = len(features)
    n = len(r["t"])
    assert x.shape[1] == nf * (history + 1) and y.shape[1] == len(outputs) == 3
    assert x.shape[0] == y.shape[0] == 2 * (n - history - 1)
    assert list(groups[: n - history - 1]) == [0] * (n - history - 1)
    # Each row is the window of the recording's features, newest first.
    rec = a.read_recording(tmp_path / "r.csv")
    cols = {"u": rec["states"][:, 3], "v": rec["states"][:, 4], "r": rec["states"][:, 5]}
    for k in range(rec["commands"].shape[1]):
        cols[f"f{k + 1}"] = rec["commands"][:, k]
    table = np.stack([cols[f] for f in features], axis=1)
    for i in range(n - history - 1):
        newest_first = table[i : i + history + 1][::-1].reshape(-1)
        assert np.array_equal(x[i], newest_first), f"pair {i}"
    assert np.all(np.isfinite(y)) and np.any(y != 0)


def test_weights_round_trip(tmp_path):
    spec = a.Spec.load(ROOT / "asv.toml")
    state, meta = a.load_weights(ROOT / "weights/paper.safetensors", spec)
    assert state["0.weight"].shape == (64, 161) and meta["activation"] == "tanh"
    try:
        import torch
    except ImportError:
        torch = None
    if torch is not None:
        # A torch nn.Sequential's state dict, trained or not, saves as it loads.
        net = torch.nn.Sequential(torch.nn.Linear(161, 64), torch.nn.Tanh(), torch.nn.Linear(64, 64),
                                  torch.nn.Tanh(), torch.nn.Linear(64, 3)).double()
        net.load_state_dict({k: torch.from_numpy(v) for k, v in state.items() if "." in k})
        saved = dict(net.state_dict())
    else:
        saved = {k: v for k, v in state.items() if "." in k}
    scaling = {k: v for k, v in state.items() if "." not in k}
    a.save_weights(tmp_path / "w.safetensors", {**saved, **scaling}, spec, metadata={"note": "round trip"})
    back, meta2 = a.load_weights(tmp_path / "w.safetensors", spec)
    assert set(back) == set(state)
    for k in state:
        assert back[k].tobytes() == state[k].tobytes(), k
    assert meta2["note"] == "round trip" and meta2["features"] == meta["features"]
    # The file written from Python drives the controller as the original does,
    # and so does the state dict itself.
    sc = a.Scenario.from_dict({"simulation": {"duration": 1.0, "convergence_time": 0.5}})
    runs = [a.simulate(sc, a.Controller(spec, "pretrained", weights=str(w)), seed=1)["commands"]
            for w in (ROOT / "weights/paper.safetensors", tmp_path / "w.safetensors")]
    c = a.Controller(spec, "pretrained", weights=str(ROOT / "weights/paper.safetensors"))
    c.set_weights({**saved, **scaling})
    runs.append(a.simulate(sc, c, seed=1)["commands"])
    assert runs[0].tobytes() == runs[1].tobytes() == runs[2].tobytes()


def test_diagnose_finds_the_hull_error(asv, tmp_path):
    # The nominal model against the paper's simulated vessel (Table I "Sim"
    # hull, wind, waves, current): the report names what the model misses.
    asv("excite", "--duration", "120", "--seed", "1", "--out", tmp_path / "train.csv")
    asv("excite", "--duration", "60", "--seed", "2", "--out", tmp_path / "held.csv")
    report = a.diagnose(ROOT / "specs/nominal.toml", tmp_path / "train.csv", tmp_path / "held.csv")
    assert report["findings"], report.keys()
    js = tmp_path / "d.json"
    asv("diagnose", "--model", ROOT / "specs/nominal.toml", "--recording", tmp_path / "train.csv",
        "--heldout", tmp_path / "held.csv", "--out", tmp_path / "d", "--json", js, "--quiet")
    import json
    cli = json.loads(js.read_text())
    cli.pop("patched_model", None)
    ours = {k: v for k, v in report.items() if k not in ("patched_source", "patched_model")}
    assert ours == cli
