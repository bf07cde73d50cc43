"""examples/python/train_in_torch.py runs: it trains, saves and compares with
PyTorch, and says so and exits 0 without it."""

import importlib.util
import subprocess
import sys

from conftest import ROOT


def test_train_in_torch_example(tmp_path):
    p = subprocess.run(
        [sys.executable, str(ROOT / "examples/python/train_in_torch.py"), "--runs", "5", "--epochs", "2",
         "--seeds", "1", "--out", str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    if importlib.util.find_spec("torch") is None:
        assert "PyTorch is not installed" in p.stdout and "skipping" in p.stdout, p.stdout
    else:
        assert (tmp_path / "weights.safetensors").exists(), p.stdout
        assert "these weights" in p.stdout and "shipped weights" in p.stdout, p.stdout
