"""Bad inputs raise exceptions with the library's located message; none crashes."""

import numpy as np
import pytest

import asv_nmpc as a
from conftest import ROOT


@pytest.fixture(scope="module")
def nominal():
    spec = a.Spec.load(ROOT / "specs/nominal.toml")
    x_ref, u_ref = a.reference_window(spec, a.Scenario.paper(), 0.0)
    return spec, a.Controller(spec, "nominal"), x_ref, u_ref


def test_wrong_shapes_dtypes_and_nan(nominal):
    spec, c, x_ref, u_ref = nominal
    x = x_ref[0].copy()
    with pytest.raises(ValueError, match=r"x must have shape \(6,\), found \(5,\)"):
        c.step(x[:5], x_ref, u_ref)
    with pytest.raises(ValueError, match=r"x_ref must have shape \(41, 6\), found \(40, 6\)"):
        c.step(x, x_ref[:-1], u_ref)
    with pytest.raises(ValueError, match=r"u_ref must have shape \(40, 4\)"):
        c.step(x, x_ref, u_ref[:, :3].copy())
    with pytest.raises(TypeError):
        c.step(x.astype(np.int64), x_ref, u_ref)
    with pytest.raises(TypeError):
        c.step(list(x), x_ref, u_ref)
    bad = x_ref.copy()
    bad[3, 2] = np.nan
    with pytest.raises(ValueError, match=r"x_ref has a non-finite value \(NaN\) at flat index 20"):
        c.step(x, bad, u_ref)
    with pytest.raises(ValueError, match="non-finite"):
        c.step(np.full(6, np.inf), x_ref, u_ref)
    # Still usable after the errors.
    assert c.step(x, x_ref, u_ref).shape == (4,)
    assert c.steps == 1


def test_wrong_spec_and_settings(tmp_path):
    with pytest.raises(a.AsvError, match=r"paper.toml:5:2"):
        a.Spec.load(ROOT / "scenarios/paper.toml")
    with pytest.raises(a.AsvError, match="No such file"):
        a.Spec.load(tmp_path / "missing.toml")
    spec = a.Spec.load(ROOT / "specs/nominal.toml")
    with pytest.raises(a.AsvError, match="unknown controller `mpc`"):
        a.Controller(spec, "mpc")
    with pytest.raises(a.AsvError, match="give weights=PATH"):
        a.Controller(a.Spec.load(ROOT / "asv.toml"), "pretrained")
    with pytest.raises(a.AsvError, match="no residual network"):
        a.Controller(spec, "pretrained", weights=str(ROOT / "weights/paper.safetensors"))
    # The output-bias estimate acts through the residual: a spec without one is refused.
    with pytest.raises(a.AsvError, match="no residual network"):
        a.Controller(spec, "offset-free")
    with pytest.raises(a.AsvError, match="catamaran.safetensors"):
        a.Controller(a.Spec.load(ROOT / "asv.toml"), "pretrained", weights=str(ROOT / "weights/catamaran.safetensors"))
    with pytest.raises(ValueError, match="unknown field `bogus`"):
        a.Controller(spec, "nominal", bogus=1)
    with pytest.raises(a.AsvError, match="solver"):
        a.Controller(spec, "nominal", solver="fast")


def test_bad_scenarios_recordings_and_weights(tmp_path):
    with pytest.raises(a.AsvError, match="unknown field `duratio`"):
        a.Scenario.from_dict({"simulation": {"duratio": 3}})
    with pytest.raises(a.AsvError):
        a.Scenario.from_toml("[simulation]\nduration = -1\n")
    # A spec of 4 thrusters against the catamaran's 2.
    cat = a.Scenario.load(ROOT / "scenarios/catamaran.toml")
    with pytest.raises(a.AsvError, match="thrusters"):
        a.simulate(cat, a.Controller(a.Spec.load(ROOT / "specs/nominal.toml"), "nominal"), duration=1.0)
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y,psi,u,v,r,f1\n0,0,0,0,0,0,0,zero\n")
    with pytest.raises(a.AsvError, match="bad.csv: line 2, column `f1`"):
        a.read_recording(bad)
    with pytest.raises(ValueError, match="states must have shape"):
        a.write_recording(tmp_path / "w.csv", np.arange(10.0) * 0.1, np.zeros((10, 5)), np.zeros((10, 4)))
    with pytest.raises(a.AsvError, match="fewer|at least|rows"):
        a.write_recording(tmp_path / "w.csv", np.arange(3.0) * 0.1, np.zeros((3, 6)), np.zeros((3, 4)))
    spec = a.Spec.load(ROOT / "asv.toml")
    state, _ = a.load_weights(ROOT / "weights/paper.safetensors")
    wrong = dict(state)
    wrong["2.weight"] = wrong["2.weight"][:, :10]
    with pytest.raises(a.AsvError, match=r"tensor `2.weight` has shape \[64, 10\]; \[out, 64\] expected"):
        a.save_weights(tmp_path / "w.safetensors", wrong, spec)
    nan = dict(state)
    nan["0.bias"] = nan["0.bias"].copy()
    nan["0.bias"][7] = np.nan
    with pytest.raises(a.AsvError, match="non-finite value at flat index 7"):
        a.save_weights(tmp_path / "w.safetensors", nan, spec)
    with pytest.raises(a.AsvError, match="not a layer"):
        a.save_weights(tmp_path / "w.safetensors", {**state, "extra.weight": np.zeros(3)}, spec)
    with pytest.raises(a.AsvError, match="metadata `features` is missing"):
        a.save_weights(tmp_path / "w.safetensors", state)
    assert not (tmp_path / "w.safetensors").exists()
    with pytest.raises(ValueError, match="floating-point"):
        a.save_weights(tmp_path / "w.safetensors", {**state, "0.bias": np.zeros(64, dtype=np.int32)}, spec)
