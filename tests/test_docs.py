"""The documents generated from committed results match those results; the README's examples run."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_readme_python_examples_run():
    """Every ```python block of the README runs as written (the RL one with a tiny budget)."""
    import re

    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 4
    assert any("TrainConfig" in b for b in blocks)
    for block in blocks:
        code = block.replace('timesteps=1_000_000, out="runs/readme"', 'timesteps=2000, num_swarms=1, max_episode_steps=30, '
                             'out=str(tmp / "run"), progress=False')  # fmt: skip
        code = code.replace("episodes=5)", "episodes=1, max_episode_steps=30)")
        namespace = {"tmp": Path(__import__("tempfile").mkdtemp())}
        exec(compile(code, "README.md", "exec"), namespace)


def test_sampled_cbf_doc_is_generated_from_the_committed_results():
    r = subprocess.run([sys.executable, str(ROOT / "docs" / "make_sampled_cbf.py"), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_rl_doc_is_generated_from_the_committed_results():
    if not (ROOT / "docs" / "results" / "rl" / "throughput.json").exists():
        pytest.fail("docs/results/rl is missing its results")
    r = subprocess.run([sys.executable, str(ROOT / "docs" / "make_rl.py"), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
