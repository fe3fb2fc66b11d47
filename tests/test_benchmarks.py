"""Benchmarks run as smoke tests so they cannot rot (their numbers are not asserted)."""

import importlib.util
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"


@pytest.mark.parametrize(
    "name",
    ["bench_core", "bench_cbf", "bench_sweep", "bench_rl", "bench_peers", pytest.param("bench_scale", marks=pytest.mark.slow)],
)
def test_benchmark_quick(name):
    spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    result = mod.main(["--quick"])
    assert isinstance(result, dict)
    assert result


@pytest.mark.parametrize("batch", ["0", "1025"])
def test_bench_versions_refuses_a_batch_outside_the_sweeps_sizes_before_checking_anything_out(batch, capsys):
    spec = importlib.util.spec_from_file_location("bench_versions", BENCH / "bench_versions.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    with pytest.raises(SystemExit) as exc:
        mod.main(["HEAD", "--what", "slice", "--batch", batch])
    assert exc.value.code == 2
    assert "--batch must be 1..1024" in capsys.readouterr().err


def test_bench_rl_train_defaults_measures_the_train_commands_ppo():
    spec = importlib.util.spec_from_file_location("bench_rl", BENCH / "bench_rl.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    result = mod.main(["--quick", "--train-defaults"])
    assert list(result) == ["train-defaults PPO robot-steps/s"]
    assert result["train-defaults PPO robot-steps/s"] > 0
