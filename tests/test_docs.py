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


def test_readme_python_examples_run():
    """Every ```python block of the README runs as written (the RL one with a tiny budget)."""
    import re

    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 4
    for block in blocks:
        code = block.replace("learn(200_000)", "learn(640)").replace("num_swarms=16", "num_swarms=1")
        code = code.replace("trials=5", "trials=1, omegas=[3.0], min_time=3.0, progress=False")
        code = code.replace('model.save("shared.zip")', 'model.save(str(tmp / "shared.zip"))')
        code = code.replace('"policy": "shared.zip"', '"policy": str(tmp / "shared.zip")')
        namespace = {"tmp": Path(__import__("tempfile").mkdtemp())}
        exec(compile(code, "README.md", "exec"), namespace)


def test_sampled_cbf_doc_is_generated_from_the_committed_results():
    r = subprocess.run([sys.executable, str(ROOT / "docs" / "make_sampled_cbf.py"), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
