"""Train the MPC's residual network in PyTorch, on pairs from simulated recordings.

    pip install ./python torch        # once, in a venv
    python examples/python/train_in_torch.py [--runs 24] [--epochs 30] [--out out/torch]

1. Records ``--runs`` runs of the pretraining recipe (``asv dataset``'s built-in
   one, datasets/paper.toml: tracking, random-walk and random-thrust runs of
   the nominal MPC under drawn disturbances), as independent tasks on this
   machine's threads (``backend="ray"`` runs the same tasks on a Ray cluster).
2. Builds the training pairs of eq. 17-19 for asv.toml's ``[residual]`` (the
   pairs ``asv train`` trains on) and fits the same network in PyTorch: an
   ``nn.Sequential`` of Linear and Tanh, inputs standardised, outputs scaled,
   the newest sample's masked features (``[residual] newest``) kept at zero,
   validated on whole held-out recordings.
3. Saves the state dict with ``save_weights`` (the Rust loader's checks, the
   spec's layout as metadata) and reads it back.
4. Runs ``asv compare``'s grid (plain MPC, the MPC with the shipped weights,
   the MPC with these weights) on the paper's scenario over a few seeds, as
   independent tasks, and prints the comparison. The same file goes to
   ``asv compare --weights OUT/weights.safetensors`` on the command line.

Without PyTorch it says so and exits 0.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--spec", default=str(ROOT / "asv.toml"), help="the learning controller's spec")
    p.add_argument("--runs", type=int, default=24, help="dataset runs (60 s each)")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--seeds", type=int, default=3, help="comparison seeds (from 1)")
    p.add_argument("--duration", type=float, default=None, help="comparison run length, s (default: the scenario's)")
    p.add_argument("--backend", default="local", choices=["local", "ray"])
    p.add_argument("--out", default=str(ROOT / "out" / "torch"))
    args = p.parse_args()

    try:
        import torch
    except ImportError:
        print("train_in_torch: PyTorch is not installed (pip install torch); nothing to do, skipping.")
        return 0
    import numpy as np

    import asv_nmpc as a

    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    spec = a.Spec.load(args.spec)
    if spec.residual is None:
        print(f"{args.spec} has no [residual] network to train", file=sys.stderr)
        return 1
    features, history, dt, hidden, outputs, newest = spec.residual

    # 1. Recordings: runs of the dataset recipe, one task each.
    t0 = time.perf_counter()
    data = out / "data"
    tasks = a.dataset_tasks(str(ROOT / "specs/nominal.toml"), str(data), args.runs)
    info = a.sweep(tasks, backend=args.backend)
    files = [data / r["file"] for r in info]
    print(f"recorded {len(files)} runs into {data} in {time.perf_counter() - t0:.1f} s")

    # 2. The pairs of eq. 17-19, split by recording (whole runs held out).
    x, y, groups = a.training_pairs(spec, files, return_groups=True)
    held = groups % 5 == 4
    if not held.any() or held.all():
        held = groups == groups.max()
    print(f"{x.shape[0]} pairs ({x.shape[1]} inputs, {y.shape[1]} outputs), {int(held.sum())} held out")
    mean, std = x[~held].mean(axis=0), x[~held].std(axis=0)
    std[std < 1e-9] = 1.0
    scale = y[~held].std(axis=0)
    scale[scale < 1e-9] = 1.0

    torch.manual_seed(1)
    sizes = [x.shape[1], *hidden, y.shape[1]]
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(torch.nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(torch.nn.Tanh())
    net = torch.nn.Sequential(*layers).double()
    # The newest sample's features come first in a window; those the spec's
    # `newest` leaves out must have a zero first-layer column.
    masked = [j for j, f in enumerate(features) if f not in newest]
    with torch.no_grad():
        net[0].weight[:, masked] = 0.0

    def tensor(v):
        return torch.from_numpy(np.ascontiguousarray(v))

    xt, yt = tensor((x[~held] - mean) / std), tensor(y[~held] / scale)
    xv, yv = tensor((x[held] - mean) / std), tensor(y[held] / scale)
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    decay = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=0.01 ** (1.0 / max(args.epochs, 1)))
    t0 = time.perf_counter()
    for epoch in range(args.epochs):
        perm = torch.randperm(xt.shape[0])
        for i in range(0, xt.shape[0], args.batch):
            b = perm[i : i + args.batch]
            opt.zero_grad()
            loss = torch.nn.functional.mse_loss(net(xt[b]), yt[b])
            loss.backward()
            opt.step()
            with torch.no_grad():
                net[0].weight[:, masked] = 0.0
        decay.step()
        if epoch % 5 == 4 or epoch == args.epochs - 1:
            with torch.no_grad():
                train = torch.nn.functional.mse_loss(net(xt), yt).item()
                val = torch.nn.functional.mse_loss(net(xv), yv).item()
            print(f"epoch {epoch + 1:3d}: train {train:.4f}, held-out {val:.4f} (scaled MSE)")
    print(f"trained in {time.perf_counter() - t0:.1f} s")

    # 3. Save (the Rust loader's checks run first) and read back.
    weights = out / "weights.safetensors"
    state = {k: v.detach() for k, v in net.state_dict().items()}
    state.update(input_mean=mean, input_std=std, output_scale=scale)
    a.save_weights(weights, state, spec, metadata={"trainer": "examples/python/train_in_torch.py"})
    back, meta = a.load_weights(weights, spec, torch=True)
    assert set(back) == set(state), (sorted(back), sorted(state))
    print(f"saved {weights} ({meta['features']}, history {meta['history']})")

    # 4. `asv compare`'s grid on the paper's scenario: one task per (controller, seed).
    seeds = range(1, args.seeds + 1)
    shipped = ROOT / "weights/paper.safetensors"
    lineup = [("plain MPC", "nominal", None), ("shipped weights", "pretrained", shipped),
              ("these weights", "pretrained", weights)]
    tasks = []
    for _, controller, w in lineup:
        tasks += a.seed_tasks(args.spec, seeds, controllers=[controller],
                              weights=None if w is None else str(w), duration=args.duration)
    t0 = time.perf_counter()
    results = a.sweep(tasks, backend=args.backend)
    print(f"compared on seeds {seeds.start}-{seeds.stop - 1} in {time.perf_counter() - t0:.1f} s")
    print(f"{'controller':<18} {'distance (m)':>12} {'heading (rad)':>13} {'F_RMS (N)':>9}")
    n = len(seeds)
    for i, (name, _, _) in enumerate(lineup):
        m = [r["metrics"] for r in results[i * n : (i + 1) * n]]
        d = np.mean([v["mean_distance_error"] for v in m])
        h = np.mean([v["mean_heading_error"] for v in m])
        f = np.mean([v["f_rms"] for v in m])
        print(f"{name:<18} {d:12.4f} {h:13.4f} {f:9.3f}")
    print(f"the same on the command line: asv compare --weights {weights} --seeds {n}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
