"""Animated GIFs of episodes: actions replayed through the env's own renderer, headless.

BipedalWalker is deterministic for a seed and a sequence of actions, so replaying the actions
an episode applied (for example the commands the sim node received) draws exactly that
episode. No ROS. Only GIF: no video encoder (ffmpeg, imageio, av) is installed here.
"""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # pygame draws off-screen, no display

from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from walker_ros.robot.walker_env import FPS, make_env

Act = Callable[[np.ndarray], np.ndarray]


def frame_count(steps: int, every: int = 2) -> int:
    """Frames `render_episode` writes for an episode of `steps` steps: the reset, every
    `every`-th step, and the last step."""
    return 1 + -(-steps // every)


def render_episode(
    actions: Iterable[np.ndarray],
    seed: int,
    hardcore: bool = False,
    out_path: str | os.PathLike = "episode.gif",
    fps: float = FPS,
    every: int = 2,
    scale: float = 0.5,
) -> int:
    """Replay `actions` from `reset(seed=seed)` and write an animated GIF; the frame count.

    The replay stops at the episode's end or when the actions run out. A frame is drawn after
    the reset, after every `every`-th step and after the last step (see `frame_count`), each
    shown for `every / fps` s: `fps=50` plays in real time. `scale` shrinks the env's 600x400
    frames (0.5: 300x200), which keeps the file small and the encoding quick.
    """
    check_options(fps, every, scale)
    env = make_env(hardcore, render_mode="rgb_array")
    try:
        env.reset(seed=seed)
        frames: list[Image.Image] = []
        play(env, actions, every, scale, frames)
    finally:
        env.close()
    save_gif(frames, out_path, every, fps)
    return len(frames)


def check_options(fps: float, every: int, scale: float) -> None:
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    if not fps > 0 or not 0 < scale <= 1:
        raise ValueError(f"need fps > 0 and 0 < scale <= 1, got fps={fps}, scale={scale}")


def play(
    env,
    actions: Iterable[np.ndarray],
    every: int = 2,
    scale: float = 0.5,
    frames: list[Image.Image] | None = None,
) -> tuple[list[float], bool, bool]:
    """Step `actions` in `env` (just reset) until its episode ends or they run out: the rewards,
    terminated and truncated. With a `frames` list (and an env made with render_mode
    "rgb_array"), the frames `render_episode` draws are appended to it; drawing does not change
    the physics."""
    capture = frames is not None
    if capture:
        frames.append(_frame(env, scale, 0, 0.0))
    rewards: list[float] = []
    total, terminated, truncated = 0.0, False, False
    for action in actions:
        _, reward, terminated, truncated, _ = env.step(np.asarray(action, dtype=np.float32))
        rewards.append(float(reward))
        total += float(reward)
        done = terminated or truncated
        if capture and (len(rewards) % every == 0 or done):
            frames.append(_frame(env, scale, len(rewards), total))
        if done:
            break
    if capture and len(rewards) % every and not (terminated or truncated):
        frames.append(_frame(env, scale, len(rewards), total))
    return rewards, bool(terminated), bool(truncated)


def save_gif(
    frames: list[Image.Image], out_path: str | os.PathLike, every: int = 2, fps: float = FPS
) -> Path:
    """An animated GIF of `frames` (from `play`), each shown for `every / fps` s."""
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(
        out,
        save_all=True,
        append_images=frames[1:],
        duration=round(1000 * every / fps),
        loop=0,
    )
    return out


def record_episode(act: Act, seed: int, hardcore: bool = False) -> tuple[list[np.ndarray], float]:
    """Run `act` (observation -> action) for one episode from `reset(seed=seed)`, without
    rendering: the actions it took (float32, clipped to [-1, 1]) and the return."""
    env = make_env(hardcore)
    try:
        obs, _ = env.reset(seed=seed)
        actions, total, done = [], 0.0, False
        while not done:
            action = np.clip(np.asarray(act(obs), dtype=np.float32), -1.0, 1.0)
            obs, reward, terminated, truncated, _ = env.step(action)
            actions.append(action)
            total += float(reward)
            done = terminated or truncated
    finally:
        env.close()
    return actions, total


def render_policy(
    act: Act,
    seed: int,
    hardcore: bool = False,
    out_path: str | os.PathLike = "episode.gif",
    fps: float = FPS,
    every: int = 2,
    scale: float = 0.5,
) -> int:
    """One episode of policy `act` as an animated GIF (see `render_episode`); the frame count."""
    actions, _ = record_episode(act, seed, hardcore)
    return render_episode(actions, seed, hardcore, out_path, fps, every, scale)


def _frame(env, scale: float, step: int, total: float) -> Image.Image:
    image = Image.fromarray(np.ascontiguousarray(env.render()))
    if scale != 1:
        size = (round(image.width * scale), round(image.height * scale))
        image = image.resize(size, Image.Resampling.BILINEAR)
    # The step counter also keeps every frame distinct: a GIF writer merges identical frames.
    ImageDraw.Draw(image).text((4, 2), f"step {step}  return {total:7.1f}", fill=(0, 0, 0))
    # Pillow's own RGB -> palette conversion costs 7x more; the scene has few colours.
    return image.quantize(colors=64, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
