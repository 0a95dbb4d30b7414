"""Record a video of an agent playing rfdan's Gymnasium environment, with Gymnasium's RecordVideo.

Not a paper method: a picture of section 3.1's loop. Each frame is the environment's
``rgb_array`` render (``rfdan/envs/render.py``): the last 32 steps, time down, as three
panels, truth (white), looks (blue; light blue where a signal was seen) and report (green
right, red wrong, grey missed). The agent is a shipped DAN (``rfdan zoo``) looking, with
the persistent report, or with ``--report`` its own report (M's):

    pip install -c constraints.txt -e '.[video]'
    python examples/record_video.py --agent A-predictive --out docs/media
"""
from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
from gymnasium.wrappers import RecordVideo

import rfdan.envs  # noqa: F401  (registers rfdan/SpectrumMonitor-v0)
from rfdan.zoo import load_policy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", default="A-predictive", help="a zoo agent (rfdan zoo)")
    parser.add_argument("--spec", default="A")
    parser.add_argument("--seed", type=int, default=0, help="the episode's seed")
    parser.add_argument("--report", action="store_true",
                        help="the agent reports (report='agent'): its own report is drawn")
    parser.add_argument("--out", type=Path, default=Path("videos"), help="a new folder")
    args = parser.parse_args()
    policy = load_policy(args.agent, report=args.report)
    env = gym.make("rfdan/SpectrumMonitor-v0", spec=args.spec, render_mode="rgb_array",
                   report="agent" if args.report else "persistent")
    env = RecordVideo(env, str(args.out), episode_trigger=lambda e: True, disable_logger=True,
                      name_prefix=f"{args.agent}-{args.spec}")
    obs, _ = env.reset(seed=args.seed)
    state, start, done, total = None, True, False, 0.0
    while not done:
        action, state = policy.predict(obs, state, episode_start=start)
        obs, reward, done, _, _ = env.step(action)
        total, start = total + reward, False
    env.close()
    video, = args.out.glob(f"{args.agent}-{args.spec}*.mp4")
    print(f"{args.agent} on {args.spec}, seed {args.seed}: episode reward {total:.2f}; wrote {video}")


if __name__ == "__main__":
    main()
