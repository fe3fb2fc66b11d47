"""Videos: ``swarm-env render`` (mp4 and GIF), the frame renderer, and RecordVideo on SwarmCBF-v0."""

import gymnasium
import numpy as np
import pytest
from PIL import Image

from swarm_env import SwarmConfig
from swarm_env._render_mixin import filter_change
from swarm_env.cli import main
from swarm_env.obstacles import Segment
from swarm_env.pipeline import SwarmPipeline
from swarm_env.rendering import SwarmRenderer

SHORT = ["--policy", "base", "--task", "gap", "--gamma", "5", "--steps", "20", "--size", "160"]


def test_render_writes_a_playable_mp4(tmp_path, capsys):
    imageio = pytest.importorskip("imageio.v2")
    pytest.importorskip("imageio_ffmpeg")
    out = tmp_path / "clip.mp4"
    assert main(["render", *SHORT, "--every", "2", "--out", str(out)]) == 0
    assert "11 frames of 160 px" in capsys.readouterr().out
    reader = imageio.get_reader(out)
    frames = [f for f in reader]
    assert reader.get_meta_data()["fps"] == pytest.approx(25.0)  # real time: 1 / (T_c * every)
    reader.close()
    assert len(frames) == 11  # the start state, then every 2nd of 20 steps
    assert frames[0].shape == (160, 160, 3)


def test_render_writes_a_gif(tmp_path):
    out = tmp_path / "clip.gif"
    assert main(["render", *SHORT, "--every", "5", "--fps", "20", "--out", str(out)]) == 0
    gif = Image.open(out)
    assert (gif.n_frames, gif.size) == (5, (160, 160))
    assert gif.info["duration"] == 50  # 20 frames/s
    assert len(gif.getpalette()) // 3 <= 32


def test_render_runs_random_without_the_filter(tmp_path, capsys):
    out = tmp_path / "random.gif"
    assert main(["render", "--policy", "random", "--gamma", "none", "--steps", "3", "--size", "64", "--out", str(out)]) == 0
    assert "no filter" in capsys.readouterr().out
    assert Image.open(out).n_frames == 4


def test_render_runs_a_trained_run_folder(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from pathlib import Path

    run = Path(__file__).resolve().parent / "data" / "gap-ppo-v0"
    out = tmp_path / "ppo.gif"
    with pytest.warns(UserWarning, match="parameters this version does not take"):  # the 0.1.0 run's task
        assert main(["render", "--policy", str(run), "--steps", "4", "--size", "64", "--out", str(out)]) == 0
    assert f"of {run} on gap" in capsys.readouterr().out
    assert Image.open(out).n_frames == 5


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--policy", "nope", "--out", "x.gif"], "--policy 'nope': no run folder or model at nope"),
        (["--fps", "0", "--out", "x.gif"], "--fps must be > 0, got 0"),
        (["--out", "x.avi"], "--out must end in .mp4 or .gif, got 'x.avi'"),
        (["--every", "0", "--out", "x.gif"], "--every must be >= 1, got 0"),
        (["--size", "100", "--out", "x.gif"], "--size must be a multiple of 16"),
        (["--gamma", "-1", "--out", "x.gif"], "--gamma takes numbers > 0 or 'none'"),
    ],
)
def test_render_rejects_bad_input_with_one_line(tmp_path, capsys, monkeypatch, flags, message):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        main(["render", *flags])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert not list(tmp_path.iterdir())  # nothing written


def test_record_video_writes_an_mp4(tmp_path):
    pytest.importorskip("moviepy")
    imageio = pytest.importorskip("imageio.v2")
    env = gymnasium.make("SwarmCBF-v0", render_mode="rgb_array", max_episode_steps=10)
    assert env.metadata["render_fps"] == 50  # 1 / T_c: real time
    env = gymnasium.wrappers.RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda k: True, disable_logger=True)
    obs, info = env.reset(seed=0)
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(info["reference_action"])
        done = terminated or truncated
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    reader = imageio.get_reader(video)
    frames = [f for f in reader]
    reader.close()
    assert len(frames) >= 10  # a frame per step (and RecordVideo's of the reset)
    assert frames[0].shape == (480, 480, 3)
    assert frames[-1].std() > 10  # a drawn frame, not a blank one


def test_render_fps_follows_the_control_period():
    env = gymnasium.make("SwarmCBF-v0", render_mode="rgb_array", T_c=0.05)
    assert env.metadata["render_fps"] == 20


def test_filter_change_is_the_reports_intervention_and_colours_the_discs():
    cfg = SwarmConfig(n_robots=2, field="none")
    pipe = SwarmPipeline(cfg, gamma=5.0)
    pipe.reset(positions=[[[0.0, 0.0], [1.0, 0.0]]])
    push = np.array([[[1.0, 0.0], [-1.0, 0.0]]])  # into each other: the filter must brake both
    changes = []
    for _ in range(5):
        _, _, _, _, infos = pipe.step(push)
        change = filter_change(pipe, 0)
        np.testing.assert_allclose(change, infos.robot["cbf"]["intervention"][0] * pipe.action_scale)
        changes.append(change)
    assert max(c.max() for c in changes) > 0
    renderer = SwarmRenderer(cfg, size_px=160, intervention_scale=1.0)
    calm = renderer.draw(pipe.core, 0, intervention=np.zeros(2))
    braked = renderer.draw(pipe.core, 0, intervention=np.full(2, 5.0))
    redness = [int(np.sum((f[..., 0].astype(int) - f[..., 2].astype(int)) > 60)) for f in (calm, braked)]
    assert redness[1] > redness[0] + 100  # the braked robots' discs turn red


def test_no_filter_no_change_and_obstacles_drawn():
    wall = Segment([0.5, -3.0], [0.5, 3.0])
    cfg = SwarmConfig(n_robots=2, field="none", obstacles=(wall,))
    pipe = SwarmPipeline(cfg, gamma=None)
    pipe.reset(positions=[[[-1.0, 0.0], [-1.0, 1.0]]])
    pipe.step(np.zeros((1, 2, 2)))
    np.testing.assert_array_equal(filter_change(pipe, 0), [0.0, 0.0])
    frame = SwarmRenderer(cfg, size_px=160).draw(pipe.core, 0, title="a title")
    grey = np.all(np.abs(frame.astype(int) - 90) < 10, axis=-1)
    assert grey.sum() > 100  # the wall


def test_renderer_rejects_bad_sizes():
    with pytest.raises(ValueError, match="size_px must be an int >= 64"):
        SwarmRenderer(SwarmConfig(), size_px=10)
    with pytest.raises(ValueError, match="intervention_scale must be > 0"):
        SwarmRenderer(SwarmConfig(), intervention_scale=0.0)


def test_render_benchmark_runs_quick(capsys):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_render.py"
    spec = importlib.util.spec_from_file_location("bench_render", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    rates = bench.main(["--quick"])
    assert set(rates) >= {"draw 160px", "episode (step + draw) 160px"}
    assert all(v > 0 for v in rates.values())
    assert "load average" in capsys.readouterr().out
