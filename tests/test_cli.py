import json
import subprocess
import sys

import pandas as pd
import pytest

from swarm_env.cli import main


def test_sweep_plot_timeseries(tmp_path, capsys):
    out = tmp_path / "res"
    assert (
        main(
            [
                "sweep",
                "--case",
                "1",
                "--out",
                str(out),
                "--gammas",
                "none",
                "5",
                "--omegas",
                "6",
                "--trials",
                "1",
                "--no-progress",
            ]
        )
        == 0
    )
    df = pd.read_csv(out / "results.csv")
    assert set(df.controller) == {"none", "gamma=5"}
    assert (out / "run.json").exists()
    assert (out / "frequency_response.png").exists()
    (out / "frequency_response.png").unlink()
    assert main(["plot", str(out)]) == 0
    assert (out / "frequency_response.png").exists()
    assert (
        main(
            [
                "timeseries",
                "--periods",
                "0.5",
                "--duration",
                "1",
                "--gammas",
                "none",
                "1",
                "--out",
                str(tmp_path / "ts"),
            ]
        )
        == 0
    )
    assert (tmp_path / "ts" / "timeseries_case1_T0.5.png").exists()
    assert "gamma=5" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv",
    [
        ["sweep", "--gammas", "-1"],
        ["sweep", "--omegas", "abc"],
        ["sweep", "--trials", "0"],
        ["sweep", "--policy", "nopath"],
        ["sweep", "--max-batch", "0", "--omegas", "6", "--trials", "1"],
        ["timeseries", "--duration", "-1"],
    ],
)
def test_bad_arguments_exit_with_a_message(argv, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert "error" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["train", "--timesteps", "0"], "--timesteps"),
        (["train", "--num-swarms", "0"], "--num-swarms"),
        (["train", "--gamma", "abc"], "--gamma "),
        (["evaluate", "--episodes", "0"], "--episodes"),
        (["evaluate", "--gammas", "-1"], "--gammas"),
        (["evaluate", "--policy", "p=/nonexistent/run"], "--policy"),
        (["safety", "--steps", "0"], "--steps"),
        (["safety", "--gammas", "x"], "--gammas"),
    ],
)
def test_new_commands_name_the_flag_and_write_nothing(argv, flag, tmp_path, capsys):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert flag in err
    assert err.count("\n") == 1  # one line
    assert not out.exists()


def test_plot_without_results(tmp_path):
    with pytest.raises(SystemExit, match=r"no results\.csv"):
        main(["plot", str(tmp_path)])


@pytest.mark.parametrize("command", [[], ["sweep"], ["plot"], ["timeseries"], ["safety"], ["train"], ["evaluate"]])
def test_help(command):
    r = subprocess.run([sys.executable, "-m", "swarm_env.cli", *command, "--help"], capture_output=True, text=True)
    assert r.returncode == 0
    assert "usage: swarm-env" in r.stdout


def test_sweep_on_a_local_dask_cluster(tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "dask"
    argv = ["sweep", "--out", str(out), "--gammas", "none", "5", "--omegas", "6", "--trials", "2", "--no-progress"]
    assert main([*argv, "--scheduler", "local"]) == 0
    serial = tmp_path / "serial"
    assert main([*argv[:2], str(serial), *argv[3:]]) == 0
    key = ["controller", "omega", "trial"]
    a = pd.read_csv(out / "results.csv").sort_values(key)["rho_Tf"].to_numpy()
    b = pd.read_csv(serial / "results.csv").sort_values(key)["rho_Tf"].to_numpy()
    assert a.tolist() == pytest.approx(b.tolist(), rel=1e-12)


def test_sweep_with_both_cbf_conditions_plots_and_records_the_condition(tmp_path):
    import pandas as pd

    from swarm_env.cli import main

    assert main(["sweep", "--gammas", "none", "5", "--omegas", "3", "--trials", "1", "--cbf-condition", "paper", "sampled",
                 "--out", str(tmp_path), "--no-progress"]) == 0  # fmt: skip
    rows = pd.read_csv(tmp_path / "results.csv")
    assert sorted(rows["controller"]) == ["gamma=5 paper", "gamma=5 sampled", "none"]
    assert set(rows["condition"].dropna()) == {"paper", "sampled"}
    assert (tmp_path / "frequency_response.png").exists()


def test_errors_are_one_line_with_exit_codes_and_ctrl_c_says_how_to_resume(tmp_path, capsys, monkeypatch):
    from swarm_env import cli

    with pytest.raises(SystemExit) as e:
        cli.main(["sweep", "--omegas", "1e-9", "--out", str(tmp_path / "a")])
    assert e.value.code == 2
    assert "GiB" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()  # checked before anything was written
    (tmp_path / "f").write_text("x")
    with pytest.raises(SystemExit) as e:
        cli.main(["sweep", "--quick", "--out", str(tmp_path / "f")])
    assert e.value.code == 2
    assert "is a file" in capsys.readouterr().err

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("swarm_env.evaluation.frequency_sweep", interrupted)
    assert cli.main(["sweep", "--quick", "--out", str(tmp_path / "b"), "--no-progress"]) == 130
    assert "interrupted: 0 rows saved; rerun the same command to resume" in capsys.readouterr().err

    def broken(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr("swarm_env.evaluation.frequency_sweep", broken)
    assert cli.main(["sweep", "--quick", "--out", str(tmp_path / "c"), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "RuntimeError: disk on fire" in err
    assert "Traceback" not in err
    with pytest.raises(RuntimeError):
        cli.main(["--debug", "sweep", "--quick", "--out", str(tmp_path / "c"), "--no-progress"])


def test_sweep_set_changes_the_model_records_it_and_refuses_a_resume_with_another_value(tmp_path, capsys):
    out = tmp_path / "m"
    base = ["sweep", "--out", str(out), "--gammas", "none", "--omegas", "3", "--trials", "1", "--no-progress"]
    assert main([*base, "--set", "m=0.5", "--set", "layout_center=8,0"]) == 0
    info = json.loads((out / "run.json").read_text())
    assert info["overrides"] == {"m": 0.5, "layout_center": [8.0, 0.0]}
    assert info["swarm_config"]["m"] == 0.5
    assert info["swarm_config"]["layout_center"] == [8.0, 0.0]
    heavy = pd.read_csv(out / "results.csv")
    # the parameter reaches the physics: the default mass gives another response from the same start
    assert main([*base[:2], str(tmp_path / "default"), *base[3:], "--set", "layout_center=8,0"]) == 0
    default = pd.read_csv(tmp_path / "default" / "results.csv")
    assert heavy.rho_Tf.iloc[0] != default.rho_Tf.iloc[0]
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main([*base, "--set", "m=2"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "m: 0.5 there, 2.0 now" in err


@pytest.mark.parametrize(
    ("pair", "message"),
    [
        ("m=-1", "m must be > 0"),
        ("mm=1", "Did you mean 'm'"),
        ("m", "FIELD=VALUE"),
        ("T_c=abc", "T_c must be a real number"),
        ("obstacles=()", "set it from Python"),
        ("layout_shape=5,4", "has 20 places for n_robots=36"),
    ],
)
def test_sweep_set_rejects_bad_values_before_writing_anything(pair, message, tmp_path, capsys):
    out = tmp_path / "bad"
    with pytest.raises(SystemExit) as exc:
        main(["sweep", "--case", "2", "--out", str(out), "--set", pair, "--no-progress"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "--set" in err
    assert message in err
    assert not out.exists()


def test_sweep_workers_are_checked(tmp_path, capsys):
    from swarm_env import cli

    for argv, message in (
        (["--workers", "0"], "--workers must be >= 1"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "not both"),
    ):
        with pytest.raises(SystemExit) as e:
            cli.main(["sweep", "--quick", "--out", str(tmp_path / "w"), "--no-progress", *argv])
        assert e.value.code == 2
        assert message in capsys.readouterr().err
    assert not (tmp_path / "w").exists()


def test_version_prints_the_package_version(capsys):
    import swarm_env

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"swarm-env {swarm_env.__version__}"
    r = subprocess.run([sys.executable, "-m", "swarm_env.cli", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == f"swarm-env {swarm_env.__version__}"


def test_kernels_cached_reads_the_numba_cache(tmp_path, monkeypatch):
    pytest.importorskip("numba")
    from swarm_env.cli import _args

    monkeypatch.delenv("SWARM_ENV_DISABLE_NUMBA", raising=False)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert _args.kernels_cached() is False  # empty cache folder
    index = tmp_path / "work" / "swarm_env" / "__pycache__" / "core._pair_loop-10.py311.nbi"
    index.parent.mkdir(parents=True)
    index.write_bytes(b"")
    assert _args.kernels_cached() is True
    (tmp_path / "other").mkdir()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "other"))
    (tmp_path / "other" / "unrelated.f-1.py311.nbi").write_bytes(b"")  # another package's kernel
    assert _args.kernels_cached() is False
    monkeypatch.setenv("SWARM_ENV_DISABLE_NUMBA", "1")
    assert _args.kernels_cached() is None  # numba not used: nothing will compile


def test_a_first_run_says_it_compiles_on_one_line_before_the_sweep(tmp_path, monkeypatch, capsys):
    from swarm_env.cli import _args

    monkeypatch.setattr(_args, "_announced", False)
    monkeypatch.setattr(_args, "kernels_cached", lambda: False)
    seen = []

    def sweep(*args, **kwargs):
        seen.append(capsys.readouterr().err)  # what was printed before the sweep started
        raise KeyboardInterrupt

    monkeypatch.setattr("swarm_env.evaluation.frequency_sweep", sweep)
    argv = ["sweep", "--quick", "--workers", "1", "--out", str(tmp_path / "a"), "--no-progress"]
    assert main(argv) == 130
    assert seen == [f"compiling numba kernels (once per install, ~{_args.COMPILE_SECONDS} s)...\n"]
    capsys.readouterr()
    assert main(argv) == 130  # once per process
    assert seen[1] == ""
    capsys.readouterr()
    monkeypatch.setattr(_args, "_announced", False)
    monkeypatch.setattr(_args, "kernels_cached", lambda: True)
    assert main(argv) == 130  # a warm cache says nothing
    assert seen[2] == ""


@pytest.mark.parametrize(
    "argv",
    [["sweep", "--set", "m=-1"], ["sweep", "--trials", "0"], ["reproduce", "--report", "."], ["evaluate", "--episodes", "0"]],
)
def test_bad_input_on_a_cold_cache_is_still_one_line(argv, tmp_path, monkeypatch, capsys):
    from swarm_env.cli import _args

    monkeypatch.setattr(_args, "_announced", False)
    monkeypatch.setattr(_args, "kernels_cached", lambda: False)
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--out", str(tmp_path / "out")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "compiling" not in err
