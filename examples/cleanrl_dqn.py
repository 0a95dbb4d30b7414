"""A DQN in one file, CleanRL-style, on rfdan's Gymnasium vector environment.

Not a paper method: a plain DQN (Mnih et al. 2015: replay, a target network, epsilon-greedy)
written top to bottom as CleanRL writes its ``dqn.py``, to show what a script of one's own
needs to train on rfdan. Three things are specific to this environment:

1. ``gymnasium.make_vec("rfdan/SpectrumMonitor-v0", num_envs=N)`` gives rfdan's batched
   vector env (all copies step as one numpy batch), not a ``SyncVectorEnv``;
2. its autoreset mode is Gymnasium's ``NEXT_STEP``: the call *after* an episode ends starts
   the next one, ignores its action and returns reward 0. That call is not a transition,
   so it is not stored (``autoreset`` below);
3. the agent only chooses where to look (the env reports the persistent state), and the
   learned policy is scored by ``rfdan eval``'s own harness on 100 fresh episodes.

    python examples/cleanrl_dqn.py --total-timesteps 300000
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn

import rfdan.envs  # noqa: F401  (registers rfdan/SpectrumMonitor-v0)
from rfdan.control.evaluate import evaluate
from rfdan.envs.external import PolicyController, stalest_window
from rfdan.world.sources import load_source


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--spec", default="A")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--total-timesteps", type=int, default=300_000, help="env steps, all copies")
    p.add_argument("--learning-rate", type=float, default=5e-4)
    p.add_argument("--buffer-size", type=int, default=100_000)
    p.add_argument("--gamma", type=float, default=0.9)
    p.add_argument("--target-network-frequency", type=int, default=2_000, help="env steps")
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--start-e", type=float, default=1.0)
    p.add_argument("--end-e", type=float, default=0.02)
    p.add_argument("--exploration-fraction", type=float, default=0.3)
    p.add_argument("--learning-starts", type=int, default=2_000, help="env steps")
    p.add_argument("--train-frequency", type=int, default=8, help="two gradient steps every this many env steps")
    p.add_argument("--eval-episodes", type=int, default=100)
    return p.parse_args()


class QNetwork(nn.Module):
    def __init__(self, obs_size: int, actions: int):
        super().__init__()
        self.net = nn.Sequential(nn.Flatten(), nn.Linear(obs_size, 128), nn.ReLU(),
                                 nn.Linear(128, 128), nn.ReLU(), nn.Linear(128, actions))

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, C, F) -> (B, A)
        return self.net(x)


def linear_schedule(start: float, end: float, duration: float, t: int) -> float:
    return max(end, start + (end - start) * t / duration)


def main() -> None:
    args = parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)

    envs = gym.make_vec("rfdan/SpectrumMonitor-v0", num_envs=args.num_envs, spec=args.spec)
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    shape, actions = envs.single_observation_space.shape, envs.single_action_space.n
    q_network = QNetwork(int(np.prod(shape)), actions)
    target_network = QNetwork(int(np.prod(shape)), actions)
    target_network.load_state_dict(q_network.state_dict())
    optimizer = torch.optim.Adam(q_network.parameters(), lr=args.learning_rate)

    # A replay buffer of single transitions, numpy arrays filled in a ring.
    size = args.buffer_size
    buf_obs = np.zeros((size, *shape), np.float32)
    buf_next = np.zeros((size, *shape), np.float32)
    buf_act = np.zeros(size, np.int64)
    buf_rew = np.zeros(size, np.float32)
    buf_done = np.zeros(size, np.float32)
    stored, position = 0, 0

    obs, _ = envs.reset(seed=args.seed)
    autoreset = np.zeros(args.num_envs, bool)
    start = time.perf_counter()
    for step in range(0, args.total_timesteps, args.num_envs):
        epsilon = linear_schedule(args.start_e, args.end_e,
                                  args.exploration_fraction * args.total_timesteps, step)
        if rng.random() < epsilon:
            action = rng.integers(0, actions, args.num_envs)
        else:
            with torch.no_grad():
                action = q_network(torch.from_numpy(obs)).argmax(1).numpy()
        next_obs, reward, terminated, truncated, _ = envs.step(action)

        # NEXT_STEP autoreset: where the last call ended an episode, this call only reset it
        keep = ~autoreset
        for i in np.flatnonzero(keep):
            buf_obs[position], buf_next[position] = obs[i], next_obs[i]
            buf_act[position], buf_rew[position] = action[i], reward[i]
            buf_done[position] = terminated[i]  # the horizon ends here; no bootstrap past it
            position, stored = (position + 1) % size, min(stored + 1, size)
        obs, autoreset = next_obs, terminated | truncated

        if step > args.learning_starts and step % args.train_frequency < args.num_envs:
            for _ in range(2):
                idx = rng.integers(0, stored, args.batch_size)
                with torch.no_grad():
                    target_max = target_network(torch.from_numpy(buf_next[idx])).max(1).values
                    td_target = torch.from_numpy(buf_rew[idx]) + args.gamma * target_max * (
                        1 - torch.from_numpy(buf_done[idx]))
                old_val = q_network(torch.from_numpy(buf_obs[idx])).gather(
                    1, torch.from_numpy(buf_act[idx])[:, None]).squeeze(1)
                loss = nn.functional.mse_loss(td_target, old_val)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
        if step % args.target_network_frequency < args.num_envs:
            target_network.load_state_dict(q_network.state_dict())
        if step % 50_000 < args.num_envs:
            print(f"{step:>9,} steps  {time.perf_counter() - start:>5.0f} s  epsilon {epsilon:.2f}",
                  flush=True)
    print(f"trained for {args.total_timesteps:,} steps in {time.perf_counter() - start:.0f} s")

    def policy(batch: np.ndarray) -> np.ndarray:  # observations (n, C, F) -> looks (n,)
        with torch.no_grad():
            return q_network(torch.from_numpy(batch)).argmax(1).numpy()

    source = load_source(args.spec)
    for name, controller in (("cleanrl DQN", PolicyController(policy)),
                             ("stalest window", PolicyController(stalest_window))):
        result = evaluate(controller, source, episodes=args.eval_episodes, seed=0)
        print(f"{name:<16} cumulative IoU {result.cumulative_iou:.3f} +- "
              f"{result.cumulative_iou_sem:.3f}  ({args.eval_episodes} episodes, rfdan eval seed 0)")


if __name__ == "__main__":
    main()
