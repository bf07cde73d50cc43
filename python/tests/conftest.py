"""Shared fixtures: the repository, the `asv` binary, a short scenario."""

import os
import pathlib
import shutil
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]

# CI sets ASV_NMPC_STRICT=1: what a test needs (the asv binary, Ray) must be
# there, and a missing one fails the test instead of skipping it.
STRICT = os.environ.get("ASV_NMPC_STRICT") == "1"


def skip_or_fail(reason):
    if STRICT:
        pytest.fail(f"{reason} (ASV_NMPC_STRICT=1: nothing is skipped)")
    pytest.skip(reason)


def require(module):
    """`pytest.importorskip`, failing instead under ASV_NMPC_STRICT=1."""
    try:
        return __import__(module)
    except ImportError as e:
        skip_or_fail(f"{module} is not installed: {e}")

# A few seconds of the paper's scenario, the errors counted from 1 s on.
SHORT = {"simulation": {"duration": 4.0, "convergence_time": 1.0}}
SHORT_TOML = "[simulation]\nduration = 4.0\nconvergence_time = 1.0\n"


def asv_binary():
    """The `asv` built with the workspace: $ASV_BIN, else $CARGO_TARGET_DIR/release/asv, else target/release/asv."""
    env = os.environ.get("ASV_BIN")
    if env:
        return pathlib.Path(env)
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    return target / "release" / "asv"


@pytest.fixture(scope="session")
def asv():
    b = asv_binary()
    if not b.exists():
        skip_or_fail(f"the asv binary is not built at {b} (cargo build --release -p asv-cli, or set ASV_BIN)")

    def run(*args, cwd=ROOT):
        p = subprocess.run([str(b), *map(str, args)], cwd=cwd, capture_output=True, text=True)
        assert p.returncode == 0, f"asv {' '.join(map(str, args))} failed:\n{p.stdout}\n{p.stderr}"
        return p

    return run


@pytest.fixture(scope="session")
def short_scenario(tmp_path_factory):
    p = tmp_path_factory.mktemp("scenario") / "short.toml"
    p.write_text(SHORT_TOML)
    return p
