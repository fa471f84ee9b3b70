"""Shared fixtures: the `driftfleet` command line the tests compare against (the
DRIFTFLEET_BIN the test script sets, else `driftfleet` on PATH)."""

import os
import shutil
import subprocess

import pytest


@pytest.fixture(scope="session")
def cli():
    exe = os.environ.get("DRIFTFLEET_BIN") or shutil.which("driftfleet")
    if not exe:
        pytest.fail("no driftfleet command line: set DRIFTFLEET_BIN to the binary `cargo build` made")

    def run(*args, cwd=None):
        done = subprocess.run([exe, *map(str, args)], cwd=cwd, capture_output=True, text=True)
        if done.returncode != 0:
            raise AssertionError(f"driftfleet {' '.join(map(str, args))} failed:\n{done.stderr}")
        return done.stdout

    run.exe = exe
    return run
