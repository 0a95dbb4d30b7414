"""The environment's pictures (rfdan/envs/render.py): the frame's colours by hand, the vector
envs' frames equal to single envs', and videos written by Gymnasium's RecordVideo (of a zoo
agent, its frames showing the last 20 steps and more) and SB3's VecVideoRecorder."""
import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import rfdan.envs  # noqa: E402, F401  (registers the env)
from rfdan.envs.render import (  # noqa: E402
    CELL, FALSE, GAP, HIT, LOOK, MISS, SEEN, WINDOW, EpisodeHistory, frame)

ENV_ID = "rfdan/SpectrumMonitor-v0"


def cell(image, row_from_bottom, panel, band, bands):
    """The colour at the middle of a cell: row k from the bottom (0: the newest step)."""
    y = WINDOW * CELL - CELL * row_from_bottom - CELL // 2
    x = panel * (bands * CELL + GAP) + band * CELL + CELL // 2
    return tuple(int(v) for v in image[y, x])


def test_a_frame_by_hand():
    history = EpisodeHistory(1, steps=3, bands=4)
    history.look(0, np.array([[True, True, False, False]]))
    history.reported(0, truth=np.array([[1, 0, 1, 0]]), report=np.array([[1, 1, 0, 0]]))
    history.look(1, np.array([[False, False, True, True]]))
    history.reported(1, truth=np.array([[0, 0, 0, 1]]), report=np.array([[0, 0, 0, 0]]))
    image = frame(history)
    assert image.shape == (WINDOW * CELL, 3 * 4 * CELL + 2 * GAP, 3)
    # step 0 (one row up from the bottom): truth, looks (seen where a signal), report
    assert [cell(image, 1, 0, b, 4) for b in range(4)] == [(255,) * 3, (0,) * 3, (255,) * 3, (0,) * 3]
    assert [cell(image, 1, 1, b, 4) for b in range(4)] == [SEEN, LOOK, (0,) * 3, (0,) * 3]
    assert [cell(image, 1, 2, b, 4) for b in range(4)] == [HIT, FALSE, MISS, (0,) * 3]
    # step 1 (the bottom row): a signal seen and missed by the report
    assert cell(image, 0, 1, 3, 4) == SEEN and cell(image, 0, 2, 3, 4) == MISS
    assert cell(image, 2, 0, 0, 4) == (0, 0, 0)  # no step above the first


def test_a_wrong_class_is_a_false_report():
    history = EpisodeHistory(1, steps=1, bands=2)
    history.reported(0, truth=np.array([[2, 3]]), report=np.array([[2, 1]]))
    image = frame(history)
    assert cell(image, 0, 2, 0, 2) == HIT and cell(image, 0, 2, 1, 2) == FALSE
    assert cell(image, 0, 0, 0, 2) != cell(image, 0, 0, 1, 2)  # a colour per class


def test_the_vector_envs_render_what_single_envs_render():
    from rfdan.envs.sb3_vector import sb3_vec_env
    n = 3
    vec = gym.make_vec(ENV_ID, num_envs=n, spec="B1", render_mode="rgb_array")
    singles = [gym.make(ENV_ID, spec="B1", render_mode="rgb_array") for _ in range(n)]
    vec.reset(seed=5)
    for i, env in enumerate(singles):
        env.reset(seed=5 + i)
    rng = np.random.default_rng(0)
    for _ in range(7):
        looks = rng.integers(0, vec.single_action_space.n, n)
        vec.step(looks)
        for env, look in zip(singles, looks):
            env.step(int(look))
    frames = vec.render()
    assert len(frames) == n
    for got, env in zip(frames, singles):
        np.testing.assert_array_equal(got, env.render())
    sb3 = sb3_vec_env("B1", n_envs=2, seed=5, render_mode="rgb_array")
    sb3.reset()
    sb3.step(np.array([0, 1]))
    images = sb3.get_images()
    assert len(images) == 2 and images[0].shape == frames[0].shape


def test_record_video_of_a_zoo_agent(tmp_path):
    pytest.importorskip("moviepy")  # the video extra; the dev extra installs it
    from gymnasium.wrappers import RecordVideo
    from rfdan.zoo import load_policy
    policy = load_policy("A-convlstm")
    env = RecordVideo(gym.make(ENV_ID, spec="A", render_mode="rgb_array"), str(tmp_path / "videos"),
                      episode_trigger=lambda e: True, disable_logger=True)
    frames = []
    obs, _ = env.reset(seed=0)
    state, start, done = None, True, False
    while not done:
        look, state = policy.predict(obs, state, episode_start=start)
        obs, _, done, _, _ = env.step(look)
        frames.append(env.render())
        start = False
    env.close()
    video, = (tmp_path / "videos").glob("*.mp4")
    assert video.stat().st_size > 1000
    from moviepy import VideoFileClip
    with VideoFileClip(str(video)) as clip:
        assert clip.size == [512, 256] and clip.duration > 0
    # The last frame shows the last 32 steps, each row its own step's truth (20 were asked).
    last = frames[-1]
    drawn = [(last[y:y + CELL, :160] != 0).any() for y in range(0, WINDOW * CELL, CELL)]
    truth = env.unwrapped._history.truth[0]
    want = [(truth[t] > 0).any() for t in range(len(truth) - WINDOW, len(truth))]
    assert WINDOW >= 20 and len(truth) >= WINDOW and drawn == want


def test_sb3_vec_video_recorder(tmp_path):
    pytest.importorskip("moviepy")
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.vec_env import VecVideoRecorder
    from rfdan.envs.sb3_vector import sb3_vec_env
    venv = VecVideoRecorder(sb3_vec_env("A", n_envs=2, seed=0, render_mode="rgb_array"),
                            str(tmp_path), record_video_trigger=lambda step: step == 0,
                            video_length=30)
    venv.reset()
    for _ in range(31):
        venv.step(np.array([0, 1]))
    venv.close()
    video, = tmp_path.glob("*.mp4")
    assert video.stat().st_size > 1000
