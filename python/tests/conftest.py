"""Shared paths for the tests of the Python package."""

from __future__ import annotations

import os
import pathlib
import shutil

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENES = sorted((ROOT / "scenes").glob("*.toml"))


def assur_binary() -> str:
    """The `assur` command line: $ASSUR_BIN, else the build's, else the one on PATH."""
    env = os.environ.get("ASSUR_BIN")
    if env:
        return env
    for d in [os.environ.get("CARGO_TARGET_DIR"), str(ROOT / "target"),
              os.path.expanduser("~/.cache/assur-target")]:
        if d and os.path.exists(os.path.join(d, "release", "assur")):
            return os.path.join(d, "release", "assur")
    found = shutil.which("assur")
    if found:
        return found
    pytest.fail("no `assur` binary: build it (cargo build --release) or set ASSUR_BIN")


@pytest.fixture(scope="session")
def root() -> pathlib.Path:
    return ROOT
