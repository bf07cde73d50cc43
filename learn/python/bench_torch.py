#!/usr/bin/env python3
"""PyTorch CPU training-throughput baseline for the 161-64-64-3 tanh residual MLP.

Adam (lr 1e-4), MSE loss, batch 32, synthetic dataset of 20,000 samples
(161 inputs, 3 targets), shuffled every epoch. One warm-up epoch, then
--epochs timed epochs. Prints one JSON line per dtype on stdout, e.g.

  {"framework":"pytorch","dtype":"f32","threads":1,"batch":32,
   "samples_per_s":...,"ms_per_step":...,"torch_version":"..."}

Progress/diagnostics go to stderr.
"""

import argparse
import json
import sys
import time

import torch
from torch import nn

N_IN, HIDDEN, N_OUT = 161, 64, 3


def make_net(dtype):
    return nn.Sequential(
        nn.Linear(N_IN, HIDDEN), nn.Tanh(),
        nn.Linear(HIDDEN, HIDDEN), nn.Tanh(),
        nn.Linear(HIDDEN, N_OUT),
    ).to(dtype)


def make_data(n, dtype, seed):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, N_IN, generator=g, dtype=torch.float64)
    # Smooth synthetic target from a fixed random "teacher" plus a little noise.
    w1 = torch.randn(N_IN, 32, generator=g, dtype=torch.float64) / N_IN ** 0.5
    w2 = torch.randn(32, N_OUT, generator=g, dtype=torch.float64) / 32 ** 0.5
    y = torch.tanh(x @ w1) @ w2 + 0.01 * torch.randn(n, N_OUT, generator=g, dtype=torch.float64)
    return x.to(dtype).contiguous(), y.to(dtype).contiguous()


def run_epoch(net, opt, loss_fn, x, y, batch, gen):
    n = x.shape[0]
    perm = torch.randperm(n, generator=gen)
    steps = 0
    total = 0.0
    for i in range(0, n, batch):
        idx = perm[i:i + batch]
        xb, yb = x[idx], y[idx]
        opt.zero_grad(set_to_none=True)
        loss = loss_fn(net(xb), yb)
        loss.backward()
        opt.step()
        steps += 1
        total += loss.item()
    return steps, total / steps


def bench(dtype_name, args):
    dtype = {"f32": torch.float32, "f64": torch.float64}[dtype_name]
    torch.manual_seed(args.seed)
    net = make_net(dtype)
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    loss_fn = nn.MSELoss()
    x, y = make_data(args.samples, dtype, args.seed)
    gen = torch.Generator().manual_seed(args.seed + 1)

    _, warm_loss = run_epoch(net, opt, loss_fn, x, y, args.batch, gen)  # warm-up
    steps = 0
    t0 = time.perf_counter()
    for _ in range(args.epochs):
        s, loss = run_epoch(net, opt, loss_fn, x, y, args.batch, gen)
        steps += s
    elapsed = time.perf_counter() - t0

    print(f"[{dtype_name}] warm-up loss {warm_loss:.5f}, final epoch loss {loss:.5f}, "
          f"{steps} steps in {elapsed:.3f} s", file=sys.stderr)
    return {
        "framework": "pytorch",
        "dtype": dtype_name,
        "threads": torch.get_num_threads(),
        "batch": args.batch,
        "samples_per_s": round(args.epochs * args.samples / elapsed, 1),
        "ms_per_step": round(1000.0 * elapsed / steps, 4),
        "torch_version": torch.__version__,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dtype", choices=["f32", "f64", "both"], default="both")
    ap.add_argument("--threads", type=int, default=1, help="torch.set_num_threads (default 1)")
    ap.add_argument("--epochs", type=int, default=3, help="timed epochs after one warm-up epoch")
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--samples", type=int, default=20_000)
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    torch.set_num_threads(args.threads)
    dtypes = ["f32", "f64"] if args.dtype == "both" else [args.dtype]
    for d in dtypes:
        print(json.dumps(bench(d, args), separators=(",", ":")), flush=True)


if __name__ == "__main__":
    main()
