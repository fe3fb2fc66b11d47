"""The evaluation statistics: IQM, the crossed bootstrap, the per-(controller, gamma) summary, plots, table."""

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import stats as sps

from swarm_env.evaluation import iqm, markdown_table, plot_learning_curves, plot_success_vs_gamma, stratified_bootstrap, summarize
from swarm_env.evaluation.stats import SUMMARY_COLUMNS


# ----------------------------------------------------------------------------- iqm
def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm(np.arange(100)) == pytest.approx(np.mean(np.arange(25, 75)))  # 49.5
    assert iqm(np.arange(100)) == pytest.approx(49.5)
    # outliers at both ends do not move it; the plain mean would
    x = np.r_[np.arange(100.0), [1e6, -1e6, 1e6, -1e6]]
    assert iqm(x) == pytest.approx(sps.trim_mean(x, 0.25))
    assert iqm(np.array([0.0, 0.0, 0.0, 10.0])) == pytest.approx(0.0)


def test_iqm_flattens_a_matrix_and_reduces_along_an_axis():
    m = np.arange(40.0).reshape(4, 10)
    assert iqm(m) == pytest.approx(sps.trim_mean(m.ravel(), 0.25))
    np.testing.assert_allclose(iqm(m, axis=-1), [sps.trim_mean(row, 0.25) for row in m])


# ----------------------------------------------------------------------------- bootstrap
def test_interval_contains_the_estimate_and_shrinks_with_more_episodes():
    rng = np.random.default_rng(1)
    few = rng.normal(0.5, 0.2, size=(5, 20))
    many = rng.normal(0.5, 0.2, size=(5, 500))
    est, lo, hi = stratified_bootstrap(few, reps=1000)
    est2, lo2, hi2 = stratified_bootstrap(many, reps=1000)
    assert lo < est < hi and lo2 < est2 < hi2
    assert est == pytest.approx(iqm(few))
    assert (hi2 - lo2) < 0.5 * (hi - lo)


def test_constant_scores_give_a_zero_width_interval():
    assert stratified_bootstrap(np.full((3, 7), 0.25), reps=200) == (0.25, 0.25, 0.25)


def test_seeded_interval_is_reproducible_and_the_seed_matters():
    x = np.random.default_rng(2).random((4, 30))
    a = stratified_bootstrap(x, reps=500, seed=7)
    assert stratified_bootstrap(x, reps=500, seed=7) == a
    assert stratified_bootstrap(x, reps=500, seed=8) != a


def test_one_run_gets_an_interval_from_its_episodes():
    x = np.random.default_rng(3).random((1, 50))
    est, lo, hi = stratified_bootstrap(x, reps=500)
    assert hi - lo > 0.05
    assert lo < est < hi


def test_seed_spread_is_kept_when_episodes_grow():
    """Runs are resampled once per replicate (crossed): with seeds that disagree and identical
    episodes, the interval reflects the seeds however many episodes there are."""
    run_effect = np.array([0.1, 0.3, 0.5, 0.7, 0.9])
    for episodes in (10, 1000):
        scores = np.repeat(run_effect[:, None], episodes, axis=1)
        _, lo, hi = stratified_bootstrap(scores, np.mean, reps=1000)
        assert hi - lo > 0.25  # runs redrawn within each episode would give about 0.2 / sqrt(episodes)


def test_statistic_is_any_reduction_along_the_last_axis():
    x = np.random.default_rng(4).random((3, 40))
    est, lo, hi = stratified_bootstrap(x, np.median, reps=300)
    assert est == pytest.approx(np.median(x))
    assert lo <= est <= hi


def test_chunked_replicates_match_the_reps(monkeypatch):
    """Replicates are drawn in chunks bounded in memory; any chunk size gives reps replicates."""
    import swarm_env.evaluation.stats as stats

    x = np.random.default_rng(5).random((2, 9))
    monkeypatch.setattr(stats, "_CHUNK_ELEMENTS", 18 * 7)  # 7 replicates a chunk, 50 = 7 * 7 + 1
    est, lo, hi = stratified_bootstrap(x, reps=50)
    assert lo < est < hi


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"scores": np.zeros((0, 5))}, "scores must not be empty"),
        ({"scores": np.zeros((3, 0))}, "scores must not be empty"),
        ({"scores": np.array([[0.0, np.nan]])}, "scores must be finite"),
        ({"scores": np.zeros(5)}, "scores must be a 2-d"),
        ({"scores": np.zeros((2, 2, 2))}, "scores must be a 2-d"),
        ({"scores": np.ones((2, 3)), "reps": 0}, "reps must be an integer >= 1"),
        ({"scores": np.ones((2, 3)), "reps": 2.5}, "reps must be an integer >= 1"),
        ({"scores": np.ones((2, 3)), "confidence": 1.0}, r"confidence must lie in \(0, 1\)"),
        ({"scores": np.ones((2, 3)), "confidence": 0.0}, r"confidence must lie in \(0, 1\)"),
    ],
)
def test_bootstrap_refuses_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        stratified_bootstrap(**kwargs)


@settings(max_examples=40, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(1, 5), st.integers(1, 12)), elements=st.floats(-100, 100)),
    st.sampled_from([iqm, np.mean]),
)
def test_interval_lies_within_the_scores(scores, statistic):
    est, lo, hi = stratified_bootstrap(scores, statistic, reps=50, seed=0)
    tol = 1e-9 * (1.0 + np.abs(scores).max())
    assert scores.min() - tol <= lo <= hi <= scores.max() + tol
    assert scores.min() - tol <= est <= scores.max() + tol


@settings(max_examples=25, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 4), st.integers(2, 10)), elements=st.floats(0, 1)), st.floats(-5, 5))
def test_shifting_the_scores_shifts_the_interval(scores, shift):
    a = np.array(stratified_bootstrap(scores, np.mean, reps=50, seed=3))
    b = np.array(stratified_bootstrap(scores + shift, np.mean, reps=50, seed=3))
    np.testing.assert_allclose(b, a + shift, atol=1e-9)


# ----------------------------------------------------------------------------- summarize
def _frame(rng, controllers=("base", "rl"), gammas=(np.nan, 1.0), runs=None, episodes=12, offset=None):
    """An evaluation frame: ``base`` one run ("-"), the others 3 runs; success from a per-episode
    difficulty (common random numbers) plus the controller's ``offset``."""
    runs = runs or {"base": ["-"]}
    offset = offset or {}
    difficulty = rng.random(episodes)
    rows = []
    for name in controllers:
        for run in runs.get(name, ["s0", "s1", "s2"]):
            for gamma in gammas:
                for ep in range(episodes):
                    score = difficulty[ep] + offset.get(name, 0.0) + (0.0 if name == "base" else 0.05 * rng.random())
                    rows.append({
                        "controller": name, "run": run, "gamma": gamma, "condition": "none" if np.isnan(gamma) else "paper",
                        "episode": ep, "return": -score, "success": score, "collisions": 0, "min_distance": 1.0,
                        "interventions": 0, "fragmented": False,
                    })  # fmt: skip
    return pd.DataFrame(rows)


def test_paired_difference_of_a_constant_margin_is_exact():
    rng = np.random.default_rng(0)
    base = rng.random(20) * 0.5
    rows = [{"controller": "base", "run": "-", "gamma": np.nan, "episode": k, "success": base[k]} for k in range(20)]
    rows += [
        {"controller": "rl", "run": r, "gamma": np.nan, "episode": k, "success": base[k] + 0.3}
        for r in ("a", "b", "c")
        for k in range(20)
    ]
    s = summarize(pd.DataFrame(rows), reps=300).set_index("controller")
    assert s.loc["rl", "diff"] == pytest.approx(0.3)
    assert s.loc["rl", "diff_low"] == pytest.approx(0.3)
    assert s.loc["rl", "diff_high"] == pytest.approx(0.3)
    # the scores themselves vary across episodes: their own interval is not degenerate
    assert s.loc["rl", "ci_high"] - s.loc["rl", "ci_low"] > 0.02
    assert s.loc["base", "diff"] == pytest.approx(0.0)
    assert s["condition"].isna().all()  # the frame has no condition column


def test_summarize_two_controllers_two_gammas():
    df = _frame(np.random.default_rng(1), offset={"rl": 0.2})
    df = df.sample(frac=1.0, random_state=0)  # row order must not matter, only the controllers' first appearance
    first = list(pd.unique(df["controller"]))
    s = summarize(df, reps=400)
    assert list(s.columns) == SUMMARY_COLUMNS
    assert list(s["controller"]) == [first[0], first[0], first[1], first[1]]
    assert s["gamma"].isna().tolist() == [True, False, True, False]  # "no filter" first
    rl = s[s["controller"] == "rl"]
    assert rl["n_runs"].tolist() == [3, 3] and rl["n_episodes"].tolist() == [12, 12]
    assert s[s["controller"] == "base"]["n_runs"].tolist() == [1, 1]
    assert (rl["diff_low"] > 0.15).all() and (rl["diff_high"] < 0.3).all()
    assert (s["ci_low"] <= s["iqm"]).all() and (s["iqm"] <= s["ci_high"]).all()
    assert rl["condition"].tolist() == ["none", "paper"]
    one = df[(df["controller"] == "rl") & (df["gamma"] == 1.0)]
    assert rl["mean"].iloc[1] == pytest.approx(one["success"].mean())
    assert rl["iqm"].iloc[1] == pytest.approx(iqm(one["success"]))
    assert s.attrs["metric"] == "success"


def test_summarize_diff_is_nan_without_the_baseline_at_that_gamma():
    df = _frame(np.random.default_rng(2), gammas=(np.nan, 1.0, 10.0))
    df = df[~((df["controller"] == "base") & (df["gamma"] == 10.0))]
    s = summarize(df, reps=100)
    rl = s[s["controller"] == "rl"].set_index("gamma")
    assert np.isnan(rl.loc[10.0, "diff"]) and np.isnan(rl.loc[10.0, "diff_low"])
    assert np.isfinite(rl.loc[1.0, "diff"])
    none = summarize(df, baseline=None, reps=100)
    assert none["diff"].isna().all()
    assert summarize(df, metric="return", reps=100).attrs["metric"] == "return"


def test_summarize_refuses_bad_frames():
    df = _frame(np.random.default_rng(3))
    with pytest.raises(ValueError, match="lacks the column"):
        summarize(df.drop(columns=["run"]))
    with pytest.raises(ValueError, match="lacks the column"):
        summarize(df, metric="speed")
    with pytest.raises(ValueError, match="df must not be empty"):
        summarize(df.iloc[:0])
    with pytest.raises(ValueError, match="more than one row"):
        summarize(pd.concat([df, df.iloc[:1]]))
    with pytest.raises(ValueError, match="same episodes"):
        summarize(df.drop(index=df[(df["controller"] == "rl") & (df["run"] == "s1")].index[:1]))
    with pytest.raises(TypeError, match="df must be a pandas DataFrame"):
        summarize(df.to_dict())
    with pytest.raises(ValueError, match="reps must be"):
        summarize(df, reps=0)


# ----------------------------------------------------------------------------- table and plots
def test_markdown_table_shows_intervals_and_paired_differences():
    s = summarize(_frame(np.random.default_rng(4), offset={"rl": 0.2}), reps=100)
    text = markdown_table(s)
    lines = text.strip().splitlines()
    assert len(lines) == 2 + len(s)
    assert lines[0].startswith("| controller | gamma |") and "IQM success" in lines[0]
    row = s.iloc[2]
    assert f"{row['iqm']:.3f} [{row['ci_low']:.3f}, {row['ci_high']:.3f}]" in lines[4]
    assert f"{row['diff']:+.3f} [{row['diff_low']:+.3f}, {row['diff_high']:+.3f}]" in lines[4]
    assert "| no filter |" in lines[2]
    assert "| - |" not in lines[4]
    none = markdown_table(summarize(_frame(np.random.default_rng(4)), baseline=None, reps=50))
    assert none.strip().splitlines()[2].endswith("| - |")
    with pytest.raises(ValueError, match="summary lacks the column"):
        markdown_table(s.drop(columns=["diff"]))


def test_plot_success_vs_gamma_writes_a_png(tmp_path):
    s = summarize(_frame(np.random.default_rng(5), gammas=(np.nan, 0.5, 5.0)), reps=100)
    fig = plot_success_vs_gamma(s, tmp_path / "gamma.png", title="success")
    assert (tmp_path / "gamma.png").stat().st_size > 1000
    ax = fig.axes[0]
    assert ax.get_xscale() == "log"
    labels = [t.get_text() for t in ax.get_xticklabels()]
    assert labels == ["no filter", "0.5", "5"]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["base", "rl"]
    with pytest.raises(ValueError, match="summary must be a non-empty"):
        plot_success_vs_gamma(s.iloc[:0])


def _curves(runs, gammas=(np.nan, 1.0), label="controller"):
    rng = np.random.default_rng(6)
    return pd.DataFrame(
        [
            {label: name, "run": f"s{r}", "timesteps": t, "gamma": g, "success": min(1.0, t / 4000 + 0.1 * rng.random())}
            for name in ("ppo", "sac")
            for r in range(runs)
            for t in (1000, 2000, 3000)
            for g in gammas
        ]
    )


def test_plot_learning_curves_bands_and_legend(tmp_path):
    fig = plot_learning_curves(_curves(4), tmp_path / "curves.png", by_gamma=False)
    assert (tmp_path / "curves.png").stat().st_size > 1000
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert texts == ["ppo (95 % bootstrap CI over runs)", "sac (95 % bootstrap CI over runs)"]
    line = fig.axes[0].get_lines()[0]
    assert list(line.get_xdata()) == [1000, 2000, 3000]
    # two seeds: the band is the min-max; per gamma by default with few gammas; 'algorithm' label works
    fig2 = plot_learning_curves(_curves(2, label="algorithm"), tmp_path / "few.png")
    texts2 = [t.get_text() for t in fig2.axes[0].get_legend().get_texts()]
    assert texts2[:2] == ["ppo, no filter (min-max over runs)", "ppo, gamma=1 (min-max over runs)"]
    assert len(texts2) == 4
    with pytest.raises(ValueError, match="curves lacks the column"):
        plot_learning_curves(_curves(2).drop(columns=["timesteps"]))
    with pytest.raises(ValueError, match="curves must be a non-empty"):
        plot_learning_curves(_curves(2).iloc[:0])


def test_learning_curve_line_is_the_iqm_over_runs_of_the_gamma_mean(tmp_path):
    c = _curves(5)
    fig = plot_learning_curves(c, by_gamma=False, reps=200)
    y = fig.axes[0].get_lines()[0].get_ydata()
    ppo = c[(c["controller"] == "ppo") & (c["timesteps"] == 2000)]
    assert y[1] == pytest.approx(iqm(ppo.groupby("run")["success"].mean()))


def test_the_lines_of_a_figure_stay_distinct_beyond_ten_controllers():
    from swarm_env.evaluation.results import series_style

    styles = [tuple(sorted(series_style(i).items())) for i in range(30)]
    assert len(set(styles)) == 30
    assert series_style(0)["color"] == series_style(10)["color"]
    assert series_style(0)["linestyle"] != series_style(10)["linestyle"]
