"""Shared fixtures: the repository, the CLI binary and the replay reference.

The tests compare gfm_va with the Rust side run independently: the
``plant-sim`` CLI (``target/release/plant-sim``) and ``gfm-va-replay`` (the
firmware controller driven from Rust). ``scripts/test`` builds both before
pytest; run alone, the fixtures build them with cargo if they are missing.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PARAMS = REPO / "params"
TARGET = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))


def _binary(package: str, name: str) -> Path:
    exe = TARGET / "release" / name
    if not exe.exists():
        subprocess.run(["cargo", "build", "--release", "-q", "-p", package, "--bin", name],
                       cwd=REPO, check=True)
    return exe


class Cli:
    """``plant-sim`` from target/release."""

    def __init__(self, exe: Path):
        self.exe = exe

    def __call__(self, *args, cwd=None) -> subprocess.CompletedProcess:
        return subprocess.run([str(self.exe), *map(str, args)], cwd=cwd or REPO,
                              capture_output=True, text=True)

    def json(self, *args, cwd=None):
        p = self(*args, cwd=cwd)
        assert p.returncode == 0, p.stderr
        return json.loads(p.stdout)


@pytest.fixture(scope="session")
def cli() -> Cli:
    return Cli(_binary("plant-sim", "plant-sim"))


@pytest.fixture(scope="session")
def replay() -> Path:
    return _binary("gfm-va-replay", "gfm-va-replay")


def scenario(name: str) -> Path:
    return PARAMS / "scenarios" / name
