"""Atari training benchmark: seconds per PPMO meta-epoch (rollout, inner step + meta-forward,
meta-backward, critic) at encoder levels 4, 3 and 0, and seconds and agent-steps per second of a PPO
epoch, in three configurations:

- ``float32-nchw``: float32, the separate alpha_a critic, the default memory layout (before issue 10);
- ``float32``: the same with the training convolutions on channels-last frames (issue 35; what
  ``--precision auto`` trains in where the CPU has no native bfloat16);
- ``bf16``: bfloat16 autocast and the encoder critic where there is an encoder (issue 10; ``auto`` on a
  CPU with AVX512-BF16 or AMX).

``--ceiling`` first measures what one core can do: a 2048 x 2048 matmul's GFLOP/s in float32 and
bfloat16, and the GFLOP/s of one Nature CNN forward + backward pass on a 256-frame minibatch (the
training step's unit) in both, with and without channels-last frames, so a profile can be read
against the hardware.

Each configuration runs ``--warmup`` untimed and ``--epochs`` timed (meta-)epochs with the Atari
defaults of ``distillhub distill atari`` (8 environments x 128 steps, minibatch 256, 4 policy
epochs) on one torch thread, on continuing episodes; ``--repeats R`` interleaves the configurations R
times and reports each one's median, which is what to compare on a shared machine. ``--profile``
adds torch.profiler's top operators of one epoch per run and configuration. bfloat16 is only fast
where the CPU has AVX512-BF16 or AMX (``lscpu``); elsewhere ``auto`` trains in float32.

    python benchmarks/bench_atari_train.py [--game SpaceInvaders] [--levels 4,0] [--epochs 2] [--repeats 3] [--profile]
        [--ceiling]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import pandas as pd
import torch

from distillhub.distill.ppmo import PPMORun
from distillhub.distill.ppo import PPORun
from distillhub.distill.settings import PPMOSettings, PPOSettings, family_defaults
from distillhub.learners import cnn

CONFIGS = {"float32-nchw": {"precision": "float32", "critic": "separate", "channels_last": False},
           "float32": {"precision": "float32", "critic": "separate", "channels_last": True},
           "bf16": {"precision": "bfloat16", "critic": "auto", "channels_last": True}}
PHASES = ["t_rollout", "t_meta_forward", "t_meta_backward", "t_critic"]
STEPS = 8 * 128  # agent-steps of one (meta-)epoch at the Atari defaults
# multiply-adds x 2 of one frame through the Nature CNN: conv 8x8/4, 4x4/2, 3x3/1, fc 3136->512, head 512->6
CNN_FWD_FLOP = 2 * (32 * 20 * 20 * 4 * 64 + 64 * 9 * 9 * 32 * 16 + 64 * 7 * 7 * 64 * 9 + 3136 * 512 + 512 * 6)
CONV1_FLOP = 2 * 32 * 20 * 20 * 4 * 64  # its input gradient is never needed (the frames)


def _interleaved_medians(fns: dict[str, object], reps: int) -> dict[str, float]:
    """Each function's median seconds over ``reps`` rounds, every round calling each once in turn (after one
    untimed call each), so a slow spell of a shared machine falls on all of them alike."""
    for fn in fns.values():
        fn()
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(reps):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(ts) for name, ts in times.items()}


def ceiling(reps: int = 9) -> pd.DataFrame:
    """One core's matmul GFLOP/s and the Nature CNN's achieved GFLOP/s per 256-frame forward + backward, in
    float32 and bfloat16, default and channels-last layout (interleaved, medians)."""
    from distillhub.policies import NatureCNN

    fns, flops = {}, {}
    for dtype in (torch.float32, torch.bfloat16):
        a, b = torch.randn(2048, 2048, dtype=dtype), torch.randn(2048, 2048, dtype=dtype)
        name = f"matmul 2048^2, {str(dtype)[6:]}"
        fns[name], flops[name] = (lambda a=a, b=b: a @ b), 2 * 2048**3
    frames = torch.rand(256, 4, 84, 84)
    for precision in ("float32", "bfloat16"):
        for layout in ("default", "channels-last"):
            net, x = NatureCNN(6, torch.Generator().manual_seed(0)), frames
            if layout == "channels-last":
                net, x = net.to(memory_format=torch.channels_last), frames.contiguous(memory_format=torch.channels_last)

            def step(net=net, x=x, precision=precision, layout=layout):
                cnn.CHANNELS_LAST = layout == "channels-last"  # NatureCNN.forward's own choice
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bfloat16"):
                    out = net(x)
                out.float().pow(2).mean().backward()
                cnn.CHANNELS_LAST = True

            name = f"Nature CNN fwd+bwd, 256 frames, {precision}, {layout}"
            # forward, weight gradients, and input gradients of every layer but the first (the frames need none)
            fns[name], flops[name] = step, 256 * (3 * CNN_FWD_FLOP - CONV1_FLOP)
    seconds = _interleaved_medians(fns, reps)
    return pd.DataFrame([{"what": name, "ms": 1000 * sec, "GFLOP/s": flops[name] / sec / 1e9}
                         for name, sec in seconds.items()])


def make_run(kind: str, level: int, cfg: dict, game: str, tmp: str):
    if kind == "ppo":
        s = PPOSettings(**{**family_defaults(PPOSettings, "atari"), "family": "atari", "game": game,
                           "precision": cfg["precision"]})
        run = PPORun(s, tmp)
        return run, run.epoch_step
    s = PPMOSettings(**{**family_defaults(PPMOSettings, "atari"), "family": "atari", "game": game, "encoder_level": level,
                        "precision": cfg["precision"], "critic": cfg["critic"]})
    run = PPMORun(s, tmp)
    return run, run.meta_epoch


def time_run(run, step, warmup: int, epochs: int, profile: bool) -> tuple[dict[str, float], str]:
    for _ in range(warmup):
        step()
    rows, t0 = [], time.perf_counter()
    for _ in range(epochs):
        rows.append(step())
    out = {"seconds": (time.perf_counter() - t0) / epochs}
    for phase in PHASES:
        out[phase] = sum(r.get(phase, 0.0) for r in rows) / epochs
    table = ""
    if profile:
        from torch.profiler import ProfilerActivity
        from torch.profiler import profile as torch_profile

        with torch_profile(activities=[ProfilerActivity.CPU]) as prof:
            step()
        table = prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=12, max_name_column_width=36)
    run.env.close()
    return out, table


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--game", default="SpaceInvaders")
    ap.add_argument("--levels", default="4,0", help="PPMO encoder levels to time (empty: none)")
    ap.add_argument("--configs", default=",".join(CONFIGS), help=f"which of {', '.join(CONFIGS)}")
    ap.add_argument("--epochs", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=1, help="interleave the configurations this many times; medians")
    ap.add_argument("--profile", action="store_true", help="print the top operators of one epoch per row")
    ap.add_argument("--no-ppo", action="store_true", help="skip the PPO epochs")
    ap.add_argument("--ceiling", action="store_true", help="first measure one core's matmul and Nature CNN GFLOP/s")
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.ceiling:
        print("\nOne core, one torch thread: what the hardware does and what the Nature CNN gets of it\n")
        print(ceiling().to_markdown(index=False, floatfmt=".1f"), flush=True)
    runs = [("ppmo", int(v)) for v in args.levels.split(",") if v.strip()] + ([] if args.no_ppo else [("ppo", 0)])
    if not runs:
        return
    configs = [c.strip() for c in args.configs.split(",")]
    samples: dict[tuple[str, str], list[dict[str, float]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for kind, level in runs:
                label = "PPO" if kind == "ppo" else ("PPMO full" if level == 0 else f"PPMO l={level}")
                for name in configs:
                    cfg = CONFIGS[name]
                    cnn.CHANNELS_LAST = cfg["channels_last"]
                    run, step = make_run(kind, level, cfg, args.game, tmp)
                    res, table = time_run(run, step, args.warmup, args.epochs, args.profile and rep == 0)
                    samples.setdefault((label, name), []).append(res)
                    print(f"[{rep + 1}/{args.repeats}] {label} {name}: {res['seconds']:.2f} s", flush=True)
                    if table:
                        print(f"\ntop operators, {label} {name}:\n{table}", flush=True)
    cnn.CHANNELS_LAST = True
    rows = []
    for (label, name), res in samples.items():
        row = {"run": label, "config": name}
        for key in ["seconds", *PHASES]:
            row[key] = statistics.median(r[key] for r in res)
        row["range"] = f"{min(r['seconds'] for r in res):.2f}-{max(r['seconds'] for r in res):.2f}"
        row["agent-steps/s"] = STEPS / row["seconds"]
        rows.append(row)
    df = pd.DataFrame(rows)
    print(f"\n{args.game}, 8 envs x 128 steps a (meta-)epoch, 1 torch thread, median of {args.repeats}; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores\n")
    print(df.to_markdown(index=False, floatfmt=".2f"))
    for label in df["run"].unique():
        sub = df[df["run"] == label].set_index("config")["seconds"]
        if "float32-nchw" in sub.index:
            print(f"{label}: float32-nchw {sub['float32-nchw']:.2f} s per epoch; "
                  + ", ".join(f"{name} {sub[name]:.2f} s ({sub['float32-nchw'] / sub[name]:.1f}x)"
                              for name in sub.index if name != "float32-nchw"))

if __name__ == "__main__":
    main()
