"""sc_gym.env.render.save_gif: frames of the env's rgb_array render round-trip through a GIF."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import sc_gym
from sc_gym.env.render import save_gif


def test_env_frames_round_trip_through_a_gif(tmp_path):
    env = gym.make(sc_gym.ENV_ID, render_mode="rgb_array", tau_end=0.5)
    env.reset(seed=0)
    frames = [env.render()]
    for _ in range(4):
        env.step(np.array([0.5], np.float32))
        frames.append(env.render())
    env.close()
    path = tmp_path / "ep.gif"
    save_gif(frames, path, fps=5)
    im = Image.open(path)
    assert im.n_frames == len(frames) and im.size == (frames[0].shape[1], frames[0].shape[0])
    assert im.info["duration"] == 200
    im.seek(3)
    back = np.asarray(im.convert("RGB")).astype(int)
    # GIF quantizes to a 256-colour palette: the drawing is mostly flat colours, so it survives closely
    assert np.mean(np.abs(back - frames[3].astype(int))) < 3.0


@pytest.mark.parametrize("frames, match", [([], "empty"), ([np.zeros((4, 4), np.uint8)], "H x W x 3"),
                                           ([np.zeros((4, 4, 3), np.uint8), np.zeros((5, 4, 3), np.uint8)], "equal")])
def test_bad_frames_are_refused(tmp_path, frames, match):
    with pytest.raises(ValueError, match=match):
        save_gif(frames, tmp_path / "x.gif")
    assert not (tmp_path / "x.gif").exists()
