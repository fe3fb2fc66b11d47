"""swarm-env reproduce: its committed report and CSVs regenerate from the code, its numbers are right."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _lockin import same_cell

from swarm_env import _accel
from swarm_env.cli import main
from swarm_env.evaluation import SweepResult
from swarm_env.reproduce import (
    QUICK_OMEGAS,
    SWEEPS,
    crossing,
    deviation,
    means,
    ratios,
    reproduce,
    shape,
    threshold,
    write_report,
)

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs" / "reproduction"
REPORT = ROOT / "docs" / "reproduction.md"
needs_numba = pytest.mark.skipif(
    not _accel.HAVE_NUMBA, reason="the committed CSVs were made with the numba kernels (numpy rounds differently)"
)


def _read(path: Path) -> pd.DataFrame:
    """The CSV as text: rows compare bit for bit (the sweep writes floats with repr)."""
    return pd.read_csv(path, dtype=str, keep_default_na=False)


def _assert_rows_match_the_committed_ones(new: pd.DataFrame, name: str) -> None:
    old = _read(DOCS / name / "results.csv")
    key = ["controller", "omega", "trial"]
    assert list(new.columns) == list(old.columns)
    merged = new.merge(old, on=key, how="left", suffixes=("", "_committed"), indicator=True)
    assert (merged["_merge"] == "both").all(), f"{name}: rows missing from the committed CSV"
    assert len(merged) == len(new)
    for col in new.columns:
        if col in key:
            continue
        a, b = merged[col].to_numpy(), merged[f"{col}_committed"].to_numpy()
        same = np.array([same_cell(col, x, y) for x, y in zip(a, b)], dtype=bool)
        assert same.all(), f"{name}.{col} differs from the committed CSV: {a[~same][:3]} vs {b[~same][:3]}"


def test_the_committed_report_is_generated_from_the_committed_csvs():
    text = write_report(DOCS, REPORT, figures=False, write=False)
    assert text == REPORT.read_text(), (
        "docs/reproduction.md is stale: rerun swarm-env reproduce --out docs/reproduction --report docs/reproduction.md"
    )


def test_the_report_links_every_committed_result_and_every_linked_file_exists():
    text = REPORT.read_text()
    import re

    links = set(re.findall(r"\]\((reproduction/[^)]+)\)", text))
    for link in links:
        assert (ROOT / "docs" / link).exists(), link
    committed = {
        p.relative_to(ROOT / "docs").as_posix()
        for p in DOCS.rglob("*")
        if p.is_file() and "timeseries/" not in p.as_posix() and not p.name.startswith(".")  # .sweep.lock: not in git
    }
    run_jsons = {c for c in committed if c.endswith(("run.json", "reproduce.json"))}  # provenance, not results
    assert committed - links - run_jsons == set()


@needs_numba
@pytest.mark.parametrize("name", ["case1", "case3", "case2_eta5", "study_Tc0.04", "position_x8", "alt_unnormalised_A5.093"])
def test_a_slice_of_the_committed_csvs_regenerates_bit_for_bit(name, tmp_path):
    """The shortest runs (30 s) of trials 0-1: every column to the last digit."""
    sweep = SWEEPS[name]
    omegas = [max(sweep.design()[0])]
    sweep.run(tmp_path, progress=False, omegas=omegas, trials=2)
    _assert_rows_match_the_committed_ones(_read(tmp_path / name / "results.csv"), name)


@pytest.mark.slow
@needs_numba
def test_reproduce_quick_writes_a_report_and_regenerates_the_committed_rows_bit_for_bit(tmp_path):
    out = tmp_path / "quick"
    path = reproduce(out, quick=True, progress=False, log=lambda _: None)
    assert path == out / "report.md"
    text = path.read_text()
    assert "## Verdict at a glance" in text
    assert (out / "figures" / "case1_frequency_response.png").exists()
    for name in SWEEPS:
        _assert_rows_match_the_committed_ones(_read(out / name / "results.csv"), name)
    assert (out / "timeseries_summary.csv").read_text() == (DOCS / "timeseries_summary.csv").read_text()


def test_reproduce_resumes_and_waits_for_every_experiment_before_the_report(tmp_path):
    logs: list[str] = []
    assert reproduce(tmp_path, quick=True, only=["study_Tc0.08"], progress=False, log=logs.append) is None
    assert "no report yet" in logs[-1]
    first = (tmp_path / "study_Tc0.08" / "results.csv").read_text()
    assert len(first.splitlines()) == 1 + 9 * 2  # 9 controllers x 1 omega x 2 trials
    reproduce(tmp_path, quick=True, only=["study_Tc0.08"], progress=False, log=logs.append)
    assert (tmp_path / "study_Tc0.08" / "results.csv").read_text() == first  # resumed: nothing recomputed


def test_quick_design_is_a_subset_of_the_full_one():
    full = set(np.round(SWEEPS["case1"].design()[0], 6))
    assert set(np.round(QUICK_OMEGAS, 6)) <= full
    assert SWEEPS["case1"].design(quick=True) == ([float(w) for w in QUICK_OMEGAS], 2)
    assert SWEEPS["case1_T8"].design(quick=True)[0] == SWEEPS["case1_T8"].design()[0]


# ----------------------------------------------------------------------------- the report's measures
def _result(curves: dict[str, list[float]], omegas: list[float], gain: dict[str, list[float]] | None = None) -> SweepResult:
    rows = []
    for name, values in curves.items():
        for w, v, g in zip(omegas, values, (gain or curves)[name]):
            rows.append({"controller": name, "gamma": np.nan if name == "none" else float(name.split("=")[1]), "omega": w,
                         "trial": 0, "rho_Tf": v, "gain": g, "min_distance": 0.9, "fragmented": False})  # fmt: skip
    return SweepResult(pd.DataFrame(rows))


def test_threshold_is_the_smallest_gamma_from_which_every_larger_one_matches():
    w = [0.1, 1.0, 10.0]
    curves = {"none": [1, 1, 1], "gamma=0.5": [0.5] * 3, "gamma=1": [0.95] * 3, "gamma=5": [0.8] * 3, "gamma=10": [1.0] * 3}
    res = _result(curves, w)
    assert threshold(res) == 10.0  # gamma = 1 matches, but gamma = 5 above it does not
    assert ratios(res)["gamma=1"].tolist() == pytest.approx([0.95] * 3)
    res = _result({"none": [1, 1, 1], "gamma=0.5": [0.5] * 3, "gamma=1": [0.95] * 3, "gamma=5": [1.0] * 3}, w)
    assert threshold(res) == 1.0
    assert threshold(_result({"none": [1, 1, 1], "gamma=5": [0.5] * 3}, w)) is None


def test_deviation_counts_too_much_response_like_too_little():
    res = _result({"none": [1, 1], "gamma=1": [0.5, 2.0], "gamma=5": [1.0, 1.0]}, [0.1, 1.0])
    assert deviation(res)["gamma=1"] == pytest.approx(2.0)  # the mean ratio (1.25) would hide it
    assert deviation(res)["gamma=5"] == pytest.approx(1.0)
    assert threshold(res) == 5.0


def test_cells_where_most_trials_tore_are_left_out_not_averaged_over_the_survivors():
    rows = []
    for trial in range(4):
        torn = trial > 0  # 3 of 4 torn at omega 0.1 for no CBF
        rows.append({"controller": "none", "gamma": np.nan, "omega": 0.1, "trial": trial, "rho_Tf": 9.0, "gain": 1.0,
                     "phase": 0.0, "min_distance": 0.9, "fallback_fraction": 0.0, "fragmented": torn})  # fmt: skip
        rows.append({"controller": "none", "gamma": np.nan, "omega": 1.0, "trial": trial, "rho_Tf": 1.0, "gain": 1.0,
                     "phase": 0.0, "min_distance": 0.9, "fallback_fraction": 0.0, "fragmented": trial == 0})  # fmt: skip
    res = SweepResult(pd.DataFrame(rows))
    m = means(res)["none"]
    assert np.isnan(m[0.1])
    assert m[1.0] == 1.0
    assert list(res["none"].omega) == [1.0]  # the package's responses, plots and summary use the same rule
    assert "| 0.1 | torn (3/4) |" in res.summary_markdown()


def test_the_numbers_take_gamma_from_the_gamma_column_not_from_the_name():
    rows = []
    for name, gamma, rho in (("none", np.nan, 1.0), ("slow", 0.5, 0.5), ("fast", 5.0, 1.0)):
        for w in (0.1, 1.0):
            rows.append({"controller": name, "gamma": gamma, "omega": w, "trial": 0, "rho_Tf": rho, "gain": rho,
                         "min_distance": 0.9, "fragmented": False})  # fmt: skip
    res = SweepResult(pd.DataFrame(rows))
    assert res.gammas == {"none": None, "slow": 0.5, "fast": 5.0}
    assert res.controllers == ["none", "slow", "fast"]  # by gamma, not by name
    assert list(means(res).columns) == ["none", "slow", "fast"]
    assert threshold(res) == 5.0


def test_shape_finds_interior_maxima_and_crossing_the_level_frequency():
    w = list(np.logspace(-1, 1, 15))
    falling = _result({"none": list(1 / np.asarray(w))}, w)
    assert shape(falling) == {"argmax": w[0], "falls": 14, "steps": 14, "peaks": []}
    assert crossing(falling, level=0.5) == pytest.approx(2.0)  # 1 / omega = 0.5, exact in log-log
    peaked = _result({"none": [1, 2, 3, 2, 1]}, w[:5])
    assert shape(peaked)["peaks"] == [w[2]]
    assert np.isnan(crossing(_result({"none": [1.0, 1.0]}, [0.1, 1.0]), level=0.1))


# ----------------------------------------------------------------------------- CLI
@pytest.mark.parametrize(
    ("argv", "flag"),
    [(["--only", "case9"], "--only"), (["--max-batch", "0"], "--max-batch"), (["--report", "."], "--report")],
)
def test_reproduce_cli_names_the_flag_and_writes_nothing(argv, flag, tmp_path, capsys):
    out = tmp_path / "r"
    with pytest.raises(SystemExit) as exc:
        main(["reproduce", "--out", str(out), *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert flag in err
    assert not out.exists()


def test_reproduce_cli_out_must_be_a_folder(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(SystemExit):
        main(["reproduce", "--out", str(f)])
    assert "--out" in capsys.readouterr().err


def test_reproduce_refuses_outputs_that_would_lose_data_before_running_anything(tmp_path):
    full = tmp_path / "full"
    full.mkdir()
    (full / "reproduce.json").write_text('{"quick": false}\n')
    with pytest.raises(ValueError, match="holds a full reproduction"):
        reproduce(full, quick=True, progress=False, log=lambda _: None)
    with pytest.raises(ValueError, match=r"--report .* ending in \.md"):
        reproduce(tmp_path / "q", quick=True, report=tmp_path / "q" / "case1" / "results.csv", log=lambda _: None)
    (tmp_path / "afile").write_text("x")
    with pytest.raises(ValueError, match=r"--report .* is a file, not a folder"):
        reproduce(tmp_path / "q", quick=True, report=tmp_path / "afile" / "r.md", log=lambda _: None)
    with pytest.raises(ValueError, match=r"--out .* is a file, not a folder"):
        reproduce(tmp_path / "afile" / "sub", quick=True, log=lambda _: None)
    damaged = tmp_path / "damaged"
    (damaged / "study_eta10").mkdir(parents=True)
    (damaged / "study_eta10" / "run.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"remove .*study_eta10 to recompute that experiment"):
        reproduce(damaged, quick=True, log=lambda _: None)
    assert not (tmp_path / "q").exists()
    assert sorted(p.name for p in damaged.iterdir()) == ["study_eta10"]  # nothing ran, nothing written


def test_a_resumed_sweep_keeps_the_provenance_of_the_run_that_made_its_rows(tmp_path):
    import json

    from swarm_env.evaluation import frequency_sweep, paper_controllers

    args = dict(case=1, progress=False, min_time=3.0, out=tmp_path)
    frequency_sweep(paper_controllers([None]), omegas=[6.0], trials=1, **args)
    first = json.loads((tmp_path / "run.json").read_text())
    frequency_sweep(paper_controllers([None]), omegas=[3.0], trials=2, **args)
    info = json.loads((tmp_path / "run.json").read_text())
    assert info["git_commit"] == first["git_commit"]
    assert info["trials"] == 2
    assert info["omegas"] == [3.0, 6.0]
    assert [r["rows"] for r in info["resumed"]] == [2]  # 2 trials at 3 rad/s
    frequency_sweep(paper_controllers([None]), omegas=[3.0], trials=2, **args)  # nothing left to do
    assert len(json.loads((tmp_path / "run.json").read_text())["resumed"]) == 1
