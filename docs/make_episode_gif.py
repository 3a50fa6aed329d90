"""Make ``docs/lab_episode.gif``: one ``lab`` position episode of ``SliderCrankImpact-v0`` (impact cfm)
under its default controller ``vsc_stabilizer`` (ResidualWrapper, zero residual), every 10th step
drawn with ``render_mode="rgb_array"`` (rod deflection magnified 10x) and written by
``sc_gym.env.render.save_gif``.

Run: ``python docs/make_episode_gif.py [--out docs/lab_episode.gif] [--every 10]``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import sc_gym  # noqa: E402
from sc_gym.env.episode import record_episode  # noqa: E402
from sc_gym.env.render import save_gif  # noqa: E402
from sc_gym.env.wrappers import ResidualWrapper  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "lab_episode.gif")
    ap.add_argument("--every", type=int, default=10, help="draw every N-th step")
    args = ap.parse_args(argv)
    env = ResidualWrapper(gym.make(sc_gym.ENV_ID, render_mode="rgb_array"), base="vsc_stabilizer")
    env.reset(seed=0)
    frames = [env.render()]
    steps = iter(range(1, 1 << 30))  # the step's number, counted by the frame field

    def frame(info):
        k = next(steps)
        if k % args.every == 0 or info["contact"] or info["impacts"]:
            frames.append(env.render())

    record_episode(env, lambda obs: np.zeros(1, np.float32), {"frame": frame}, reset=False)
    env.close()
    save_gif(frames, args.out, fps=15)
    print(f"{len(frames)} frames -> {args.out} ({args.out.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
