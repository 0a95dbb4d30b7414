"""``torch.compile`` of the whole unrolled sequence against eager, forward and backward,
side by side in one run (issue 31, item 3: kept only where it gains after its compile time).

Run: .venv/bin/python benchmarks/compile_sequence.py [--batches 16 32] [--calls 10]
         [--mode default]

The default ConvLSTM-DAN on spec A's shapes (101 positions, 20 bands): ``net.sequence`` and
a scalar of its outputs, then ``backward``, eager and compiled (Dynamo traces the Python time
loop into one graph, so the 101 steps are one program for Inductor to fuse). The compiled
function is the same arithmetic: its outputs and gradients are compared with eager's (max
difference printed). It prints the compile time (the first call, which traces and
compiles, minus an eager call), the best per-call time of each over ``--calls`` calls, and
how many calls the compiled one needs to pay back its compile time. 1 torch thread. Each
batch size is a new compilation (shapes are static). Run nothing else beside it.
"""
from __future__ import annotations

import argparse
import time

import torch

from rfdan.dan.config import load_config
from rfdan.dan.learner import net_config_for
from rfdan.dan.networks import build_network
from rfdan.world.observation import channels
from rfdan.world.spec_file import load_spec


def forward_backward(net, inputs):
    out, _, _ = net.sequence(inputs)
    loss = out.m.square().mean() + out.q.square().mean()
    loss.backward()
    return loss.detach()


def best_of(fn, calls: int) -> float:
    best = float("inf")
    for _ in range(calls):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", type=int, nargs="+", default=[16, 32])
    parser.add_argument("--calls", type=int, default=10)
    parser.add_argument("--mode", default="default", help="torch.compile mode")
    args = parser.parse_args()
    torch.set_num_threads(1)
    spec, config = load_spec("A"), load_config("convlstm")
    net = build_network(net_config_for(config, spec))
    x = channels(0, config.net.on_off_ages)
    compiled = torch.compile(forward_backward, mode=args.mode, dynamic=False)
    print(f"ConvLSTM-DAN, spec A ({spec.steps + 1} positions, {spec.bands} bands), 1 thread, "
          f"torch {torch.__version__}, mode {args.mode}")
    for batch in args.batches:
        inputs = torch.rand(batch, spec.steps + 1, x, spec.bands)
        net.zero_grad()
        eager_loss = forward_backward(net, inputs)
        eager_grads = [p.grad.clone() for p in net.parameters()]
        start = time.perf_counter()
        net.zero_grad()
        compiled_loss = compiled(net, inputs)
        first = time.perf_counter() - start
        diff = max([float((p.grad - g).abs().max()) for p, g in zip(net.parameters(), eager_grads)]
                   + [float((eager_loss - compiled_loss).abs())])
        eager = best_of(lambda: forward_backward(net, inputs), args.calls)
        fast = best_of(lambda: compiled(net, inputs), args.calls)
        compile_s = first - eager
        payback = (f"{compile_s / (eager - fast):,.0f} calls" if fast < eager else "never")
        print(f"  batch {batch:>3}: compile {compile_s:6.1f} s, eager {eager * 1000:7.1f} ms, "
              f"compiled {fast * 1000:7.1f} ms ({eager / fast:.2f}x), max diff {diff:.1e}, "
              f"pays back after {payback}", flush=True)


if __name__ == "__main__":
    main()
