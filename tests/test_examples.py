"""The examples are importable scripts with main(argv); smoke-run them with small budgets."""

import importlib.util
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def test_safe_base_model(tmp_path):
    res = _load("safe_base_model").main(["--steps", "300", "--frames", str(tmp_path / "f.png")])
    assert res["no CBF"] < 0.8 <= res["CBF gamma=5"] + 1e-3
    assert len(list(tmp_path.glob("f_*.png"))) == 2


def test_frequency_response(tmp_path):
    res = _load("frequency_response").main(["--trials", "1", "--omegas", "3", "--out", str(tmp_path)])
    assert len(res.rows) == 3
    assert (tmp_path / "frequency_response.png").exists()


def test_gamma_design():
    rec = _load("gamma_design").main(["--case", "3"])
    assert rec.lower < rec.upper


def test_custom_task():
    res = _load("custom_task").main(["--steps", "1500"])
    assert res["arrived"] == 1.0
    assert res["outside"] == 0  # the base model herds the swarm in, and the task ends it
    assert res["steps"] < 1500
    assert res["min_distance"] >= 0.8 - 1e-3
