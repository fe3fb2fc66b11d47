"""The reproduction script runs end to end against the current API (its --quick smoke mode)."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_make_reproduction_quick():
    shutil.rmtree(ROOT / "docs" / "quick", ignore_errors=True)  # the script caches on file existence: start clean
    r = subprocess.run(
        [sys.executable, str(ROOT / "docs" / "make_reproduction.py"), "--quick", "--no-progress"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert (ROOT / "docs" / "quick").exists()
