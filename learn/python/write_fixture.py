#!/usr/bin/env python3
"""Write safetensors fixtures for the Rust `learn` crate's residual loader.

Produces, in learn/tests/fixtures/ (relative to this script):

  torch_residual.safetensors          F32 weights + input_mean/input_std/output_scale
  torch_residual_expected.json        20 inputs h[161] and expected outputs y[3]
  torch_residual_f64.safetensors      F64 weights, no normalisation tensors
  torch_residual_f64_expected.json    20 inputs h[161] and expected outputs y[3]

Network: nn.Sequential(Linear(161,64), Tanh(), Linear(64,64), Tanh(), Linear(64,3)),
state-dict names 0.weight, 0.bias, 2.weight, 2.bias, 4.weight, 4.bias.

Expected outputs are computed in float64 from the *stored* tensors (F32 values
widened to F64), with correctly rounded dot products (math.fsum), as

    y = output_scale * net((h - input_mean) / input_std)

(for the F64 variant: y = net(h)).

Weights come from torch (torch.manual_seed(7), default nn.Linear init) when
torch is importable, otherwise from numpy (default_rng(7), same U(-1/sqrt(fan_in),
1/sqrt(fan_in)) distribution as torch's default init). The two back-ends give
different numbers; pass --backend to force one. The output is deterministic for
a given back-end and library version.
"""

import argparse
import json
import math
import os
import sys

import numpy as np

FEATURES = ["u", "v", "r", "f1", "f2", "f3", "f4"]
HISTORY = 22
N_IN = len(FEATURES) * (HISTORY + 1)  # 161
HIDDEN = [64, 64]
OUTPUTS = ["surge", "sway", "yaw"]
N_OUT = len(OUTPUTS)
DT = "0.1"
SEED = 7
N_CASES = 20

# Scale applied to the hidden-layer weights after default init so that the
# pre-activations are O(1) (tanh is exercised in its non-linear range) and the
# raw network outputs are O(0.1-1).
HIDDEN_GAIN = 2.5
OUT_GAIN = 3.0

# Per-feature ranges for the synthetic input vectors h (newest sample first).
# u [m/s], v [m/s], r [rad/s], f1..f4 normalised thruster commands.
FEATURE_OFFSET = np.array([1.0, 0.0, 0.0, 0.2, 0.2, 0.0, 0.0])
FEATURE_SCALE = np.array([0.6, 0.2, 0.15, 0.5, 0.5, 0.4, 0.4])

METADATA = {
    "format": "asv-residual-v1",
    "features": json.dumps(FEATURES, separators=(",", ":")),
    "history": str(HISTORY),
    "dt": DT,
    "hidden": json.dumps(HIDDEN, separators=(",", ":")),
    "activation": "tanh",
    "outputs": json.dumps(OUTPUTS, separators=(",", ":")),
}

LAYER_NAMES = ["0", "2", "4"]


def have_torch():
    try:
        import torch  # noqa: F401
        return True
    except Exception:
        return False


def init_weights_torch(dtype_name):
    """Default nn.Linear init under torch.manual_seed(7), returned as numpy."""
    import torch
    from torch import nn

    dtype = {"f32": torch.float32, "f64": torch.float64}[dtype_name]
    torch.manual_seed(SEED)
    net = nn.Sequential(
        nn.Linear(N_IN, HIDDEN[0], dtype=dtype),
        nn.Tanh(),
        nn.Linear(HIDDEN[0], HIDDEN[1], dtype=dtype),
        nn.Tanh(),
        nn.Linear(HIDDEN[1], N_OUT, dtype=dtype),
    )
    with torch.no_grad():
        net[0].weight.mul_(HIDDEN_GAIN)
        net[2].weight.mul_(HIDDEN_GAIN)
        net[4].weight.mul_(OUT_GAIN)
    sd = {k: v.detach().cpu().contiguous().numpy().copy() for k, v in net.state_dict().items()}
    return sd


def init_weights_numpy(dtype_name):
    """Same shapes/distribution as torch's default Linear init, numpy RNG."""
    dtype = {"f32": np.float32, "f64": np.float64}[dtype_name]
    rng = np.random.default_rng(SEED)
    dims = [N_IN] + HIDDEN + [N_OUT]
    gains = [HIDDEN_GAIN, HIDDEN_GAIN, OUT_GAIN]
    sd = {}
    for name, fan_in, fan_out, gain in zip(LAYER_NAMES, dims[:-1], dims[1:], gains):
        bound = 1.0 / math.sqrt(fan_in)
        w = rng.uniform(-bound, bound, size=(fan_out, fan_in)) * gain
        b = rng.uniform(-bound, bound, size=(fan_out,))
        sd[f"{name}.weight"] = w.astype(dtype)
        sd[f"{name}.bias"] = b.astype(dtype)
    return sd


def make_normalisation(dtype):
    rng = np.random.default_rng(SEED + 100)
    mean = rng.normal(0.0, 0.1, size=N_IN)
    std = rng.uniform(0.5, 2.0, size=N_IN)
    scale = np.array([0.3, 0.2, 0.5])
    return {
        "input_mean": mean.astype(dtype),
        "input_std": std.astype(dtype),
        "output_scale": scale.astype(dtype),
    }


def make_inputs(seed):
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((N_CASES, HISTORY + 1, len(FEATURES)))
    h = FEATURE_OFFSET + FEATURE_SCALE * z  # [case, lag, feature], lag 0 = newest
    # Rounded to 4 decimals: short in JSON, and the value written is exactly the
    # f64 the expected outputs were computed from.
    return np.round(h.reshape(N_CASES, N_IN).astype(np.float64), 4)


def dot(w_row, x):
    return math.fsum(float(a) * float(b) for a, b in zip(w_row, x))


def forward_reference(tensors, h):
    """Float64 reference forward pass from the stored tensors."""
    t = {k: np.asarray(v, dtype=np.float64) for k, v in tensors.items()}
    x = [float(a) for a in h]
    if "input_mean" in t:
        x = [xi - m for xi, m in zip(x, t["input_mean"])]
    if "input_std" in t:
        x = [xi / s for xi, s in zip(x, t["input_std"])]
    for i, name in enumerate(LAYER_NAMES):
        w = t[f"{name}.weight"]
        b = t[f"{name}.bias"]
        x = [math.fsum([dot(w[j], x), float(b[j])]) for j in range(w.shape[0])]
        if i < len(LAYER_NAMES) - 1:
            x = [math.tanh(v) for v in x]
    if "output_scale" in t:
        x = [xi * s for xi, s in zip(x, t["output_scale"])]
    return x


def save(tensors, path, use_torch):
    if use_torch:
        import torch
        from safetensors.torch import save_file

        save_file({k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in tensors.items()},
                  path, metadata=METADATA)
    else:
        from safetensors.numpy import save_file

        save_file({k: np.ascontiguousarray(v) for k, v in tensors.items()}, path, metadata=METADATA)


def canonicalise_header(path):
    """Rewrite the header so that __metadata__ keys are sorted.

    safetensors (<= 0.8.0, Rust side) serialises __metadata__ from a HashMap with a
    per-process random iteration order, so identical saves are byte-different
    (huggingface/safetensors issue #584). We re-emit the same header JSON with the
    metadata keys sorted, padded with spaces to the original header length (as
    safetensors itself pads); tensor entries, offsets and data are untouched.
    """
    with open(path, "rb") as f:
        blob = f.read()
    n = int.from_bytes(blob[:8], "little")
    raw = blob[8:8 + n]
    header = json.loads(raw.decode("utf-8"))

    def dumps(obj):
        return json.dumps(obj, separators=(",", ":"), ensure_ascii=False).encode("utf-8")

    # Our serialiser must reproduce the original bytes before we trust it.
    assert dumps(header) == raw.rstrip(b" "), "unexpected safetensors header layout"
    canon = {"__metadata__": dict(sorted(header["__metadata__"].items()))}
    canon.update((k, v) for k, v in header.items() if k != "__metadata__")
    new = dumps(canon)
    assert len(new) <= n
    new += b" " * (n - len(new))
    with open(path, "wb") as f:
        f.write(blob[:8] + new + blob[8 + n:])


def load(path):
    from safetensors import safe_open
    from safetensors.numpy import load_file

    with safe_open(path, framework="numpy") as f:
        meta = f.metadata()
    return load_file(path), meta


def check_against_torch(tensors, inputs, outputs):
    """Cross-check the reference forward pass with torch (float64)."""
    import torch

    t = {k: torch.from_numpy(np.asarray(v, dtype=np.float64)) for k, v in tensors.items()}
    x = torch.from_numpy(inputs)
    if "input_mean" in t:
        x = (x - t["input_mean"]) / t["input_std"]
    x = torch.tanh(x @ t["0.weight"].T + t["0.bias"])
    x = torch.tanh(x @ t["2.weight"].T + t["2.bias"])
    x = x @ t["4.weight"].T + t["4.bias"]
    if "output_scale" in t:
        x = x * t["output_scale"]
    err = float(np.max(np.abs(x.numpy() - np.asarray(outputs))))
    return err


def write_variant(fixtures, stem, tensors, input_seed, use_torch):
    st_path = os.path.join(fixtures, f"{stem}.safetensors")
    js_path = os.path.join(fixtures, f"{stem}_expected.json")
    save(tensors, st_path, use_torch)
    canonicalise_header(st_path)
    os.chmod(st_path, 0o644)  # safetensors creates the file 0600

    stored, meta = load(st_path)
    assert meta == METADATA, meta
    assert set(stored) == set(tensors), sorted(stored)
    for k, v in tensors.items():
        assert stored[k].dtype == v.dtype and stored[k].shape == v.shape, k
        assert np.array_equal(stored[k], v), k

    inputs = make_inputs(input_seed)
    outputs = [forward_reference(stored, h) for h in inputs]
    doc = {"inputs": inputs.tolist(), "outputs": outputs}
    with open(js_path, "w", encoding="utf-8", newline="\n") as f:
        json.dump(doc, f, separators=(",", ":"))
        f.write("\n")

    ys = np.array(outputs)
    print(f"wrote {st_path} ({os.path.getsize(st_path)} bytes, "
          f"{next(iter(stored.values())).dtype})")
    print(f"wrote {js_path} ({os.path.getsize(js_path)} bytes); "
          f"|y| mean {np.mean(np.abs(ys), axis=0).round(4).tolist()}, "
          f"max {np.max(np.abs(ys), axis=0).round(4).tolist()}")
    if have_torch():
        print(f"  torch float64 cross-check max |diff| = {check_against_torch(stored, inputs, outputs):.3e}")


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    default_out = os.path.normpath(os.path.join(here, "..", "tests", "fixtures"))
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=default_out, help="fixture directory (default: %(default)s)")
    ap.add_argument("--backend", choices=["auto", "torch", "numpy"], default="auto",
                    help="weight init back-end (auto: torch if importable)")
    args = ap.parse_args()

    use_torch = args.backend == "torch" or (args.backend == "auto" and have_torch())
    if args.backend == "torch" and not have_torch():
        sys.exit("--backend torch requested but torch is not importable")
    init = init_weights_torch if use_torch else init_weights_numpy
    if use_torch:
        import torch
        print(f"weights: torch {torch.__version__} (manual_seed({SEED}), default nn.Linear init)")
    else:
        print(f"weights: numpy {np.__version__} (default_rng({SEED}))")

    os.makedirs(args.out, exist_ok=True)

    # F32 with normalisation tensors.
    sd32 = init("f32")
    sd32.update(make_normalisation(np.float32))
    write_variant(args.out, "torch_residual", sd32, input_seed=SEED + 1, use_torch=use_torch)

    # F64 without normalisation tensors (genuine f64 weights, not widened f32).
    sd64 = init("f64")
    write_variant(args.out, "torch_residual_f64", sd64, input_seed=SEED + 2, use_torch=use_torch)


if __name__ == "__main__":
    main()
