"""Executors: the local one (in process and in worker processes) and Ray (a real local Ray with 2 CPUs).

A cell's chunks carry their own seeds, so every way of running them gives the same scores bit for bit:
in order here, in worker processes, as Ray tasks on 1 or 2 workers, and after Ray retries a task whose
worker was killed. Multi-seed distillation runs give the same datasets through Ray as run one by one.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from distillhub.api import load
from distillhub.errors import DistillhubError
from distillhub.evaluate.core import chunk_seeds, evaluate, plan_cell, run_chunk
from distillhub.evaluate.tables import evaluate_table
from distillhub.executors import Job, LocalExecutor, get_executor

try:
    from clitools import ROOT, run_cli
except ImportError:  # pragma: no cover - run from the project root
    from tests.clitools import ROOT, run_cli

TINY_DISTILL = ["--dims", "1", "--n-steps", "16", "--n-envs", "4", "--minibatch", "32", "--eval-every", "2",
                "--eval-learners", "2", "--eval-episodes", "1", "--final-learners", "4", "--final-episodes", "2",
                "--meta-epochs", "4", "--no-progress"]


def _square_plus(x: int, y: int = 0) -> int:
    return x * x + y


def _add(a: int, b: int) -> int:
    return a + b


@pytest.fixture(scope="module")
def cartpole():
    return load("cartpole-2d-k3")


# ------------------------------------------------------------------------------------------ local
def test_local_executor_keeps_job_order_and_passes_needed_results():
    jobs = [Job(_square_plus, (3,)), Job(_square_plus, (2,), {"y": 1}), Job(_add, (10,), needs=(0,))]
    seen = []
    assert LocalExecutor().run(jobs, on_done=lambda i, r: seen.append((i, r))) == [9, 5, 19]
    assert seen == [(0, 9), (1, 5), (2, 19)]
    assert LocalExecutor(processes=2).run(jobs) == [9, 5, 19]


def test_a_job_may_only_need_an_earlier_job():
    with pytest.raises(ValueError, match="not earlier jobs"):
        LocalExecutor().run([Job(_add, (1,), needs=(1,)), Job(_square_plus, (2,))])


def test_get_executor_refuses_unknown_names_and_an_address_without_ray():
    with pytest.raises(DistillhubError, match="--executor must be one of local, ray"):
        get_executor("dask")
    with pytest.raises(DistillhubError, match="--ray-address is for --executor ray"):
        get_executor("local", address="auto")
    with pytest.raises(DistillhubError, match="--workers must be a positive integer"):
        get_executor("local", workers=0)


def test_a_cell_of_one_chunk_is_the_cell_it_always_was(cartpole):
    """Chunk 0 continues the cell's generators: a one-chunk cell draws exactly what evaluate drew before chunks
    had seeds of their own (the committed tables are all one-chunk cells)."""
    plan = plan_cell(cartpole, "lambda", n_learners=6, n_episodes=5, seed=4)
    assert plan.n_chunks == 1
    from distillhub.evaluate.core import cell_seeds, score_policies

    init_seed, episode_seed = cell_seeds(4)
    g_init = torch.Generator().manual_seed(init_seed)
    specs = plan.dataset.task.impl.learner_batch  # the same calls, spelled out
    from distillhub.learners.distributions import get_distribution

    sampled = get_distribution("lambda").sample(6, g_init)
    trained = cartpole.train(specs(cartpole, sampled, g_init, torch.device("cpu")))
    with torch.no_grad():
        expected = score_policies(trained.forward, cartpole.task, 6, 5, generator=torch.Generator().manual_seed(episode_seed))
    np.testing.assert_array_equal(run_chunk(plan, 0).scores.numpy(), trained.unsort(expected).numpy())


def test_chunks_are_independent_of_each_other_and_of_the_order_they_run_in(cartpole):
    plan = plan_cell(cartpole, "random-h", n_learners=12, n_episodes=5, seed=2, max_envs=20)
    assert plan.n_chunks == 3 and chunk_seeds(2, 1) != chunk_seeds(2, 2)
    forward = [run_chunk(plan, i).scores for i in range(3)]
    backward = [run_chunk(plan, i).scores for i in (2, 1, 0)][::-1]
    for a, b in zip(forward, backward, strict=True):
        assert torch.equal(a, b)
    whole = evaluate(cartpole, "random-h", n_learners=12, n_episodes=5, seed=2, max_envs=20)
    np.testing.assert_array_equal(whole.scores, torch.cat(forward).double().numpy())
    assert "3 chunks of 4 learners" in whole.note
    in_workers = evaluate(cartpole, "random-h", n_learners=12, n_episodes=5, seed=2, max_envs=20,
                          executor=LocalExecutor(processes=2))
    np.testing.assert_array_equal(in_workers.scores, whole.scores)


def _die_in_a_helper(marker: str, x: int, wait: bool) -> int:
    """Kills the helper process it runs in, once (``marker`` records that it did); in the main process, x**2,
    the first time only once a helper has died (``wait``), so that a helper surely takes a job."""
    import multiprocessing

    if multiprocessing.parent_process() is not None and not os.path.exists(marker):
        Path(marker).write_text("killed")
        os.kill(os.getpid(), signal.SIGKILL)
    deadline = time.monotonic() + 120
    while wait and not os.path.exists(marker) and time.monotonic() < deadline:
        time.sleep(0.05)
    return x * x


def _fail(x: int) -> int:
    raise DistillhubError(f"job {x} refused")


def test_auto_shares_the_jobs_with_helper_processes_and_gets_the_same_bits(cartpole):
    """``processes="auto"`` (the command line's default): this process and a helper process take chunks
    from one queue; every chunk runs on one thread wherever it runs, so the cells are the in-process cells
    bit for bit, cart-pole and MuJoCo (whose cells are one chunk each) alike, and again when the kept helpers serve a second run."""
    from distillhub.evaluate.core import run_cells
    from distillhub.executors.local import _HELPERS, usable_cores

    reacher = load("reacher-k64")
    plans = [plan_cell(cartpole, "lambda", n_learners=12, n_episodes=2, seed=3, max_envs=4),
             plan_cell(cartpole, "xe", n_learners=6, n_episodes=2, seed=3, max_envs=4),
             plan_cell(reacher, "lambda", n_learners=4, n_episodes=2, seed=1),  # MuJoCo cells are one chunk each
             plan_cell(reacher, "lambda", n_learners=4, n_episodes=2, seed=2)]
    assert sum(p.n_chunks for p in plans) == 11
    here = run_cells(plans, LocalExecutor())
    shared = run_cells(plans, LocalExecutor(processes="auto"))
    pool = _HELPERS.get("pool")
    again = run_cells(plans, LocalExecutor(processes="auto"))
    for a, b, c in zip(here, shared, again, strict=True):
        np.testing.assert_array_equal(a.scores, b.scores)
        np.testing.assert_array_equal(a.scores, c.scores)
    if usable_cores() > 1:
        assert pool is not None and _HELPERS.get("pool") is pool  # started once, kept for the second run


def _pid_after(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def test_workers_n_runs_here_and_in_kept_helpers_and_gets_the_same_bits(cartpole):
    """Issue 38: ``processes=2`` (``--workers 2``) is this process and one warm helper, the helper kept between runs
    (no process start per call), and a ladder (jobs that need each other) still runs in fresh worker processes."""
    from distillhub.executors.local import _HELPERS

    jobs = [Job(_pid_after, (0.3,)) for _ in range(4)]
    LocalExecutor(processes=2).run(jobs)  # starts the helper (its jobs are done here while it imports torch)
    pool = _HELPERS["pool"]
    pool.submit(_pid_after, 0.0).result()  # up
    first = LocalExecutor(processes=2).run(jobs)
    second = LocalExecutor(processes=2).run(jobs)
    assert os.getpid() in first and len(set(first)) == 2  # here and one helper took jobs
    assert set(second) == set(first) and _HELPERS.get("pool") is pool  # the same helper served the second run
    ladder = LocalExecutor(processes=2).run([Job(_pid_after, (0.0,)), Job(_add, (1,), needs=(0,))])
    assert ladder[0] != os.getpid() and ladder[1] == ladder[0] + 1
    kwargs = {"n_learners": 30, "n_episodes": 2, "seed": 5}
    np.testing.assert_array_equal(evaluate(cartpole, "lambda", **kwargs).scores,
                                  evaluate(cartpole, "lambda", **kwargs, executor=LocalExecutor(processes=2)).scores)


def test_auto_redoes_the_job_of_a_helper_that_died_here(tmp_path):
    from distillhub.executors.local import usable_cores

    marker, helpers = tmp_path / "killed", usable_cores() > 1
    jobs = [Job(_die_in_a_helper, (str(marker), x, helpers)) for x in range(12)]
    seen = []
    assert LocalExecutor(processes="auto").run(jobs, on_done=lambda i, r: seen.append(i)) == [x * x for x in range(12)]
    assert sorted(seen) == list(range(12))
    if helpers:
        assert marker.read_text() == "killed"  # a helper did die, and its job was done here instead
    assert LocalExecutor(processes="auto").run([Job(_square_plus, (x,)) for x in range(4)]) == [0, 1, 4, 9]


def test_auto_raises_a_jobs_own_error_and_runs_dependent_jobs_in_order():
    with pytest.raises(DistillhubError, match="job 2 refused"):
        LocalExecutor(processes="auto").run([Job(_square_plus, (1,)), Job(_square_plus, (2,)), Job(_fail, (2,))])
    jobs = [Job(_square_plus, (3,)), Job(_add, (10,), needs=(0,))]
    assert LocalExecutor(processes="auto").run(jobs) == [9, 19]
    with pytest.raises(ValueError, match="positive integer or 'auto'"):
        LocalExecutor(processes=0)


def _children(pid: int) -> list[int]:
    kids = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                kids.append(int(entry.name))
        except (OSError, ValueError, IndexError):
            continue
    return kids


@pytest.mark.slow  # ~10-25 s on 2 cores: keeps the default run under 10 minutes
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="finds the helper process through /proc")
def test_ctrl_c_on_the_command_stops_its_helper_processes_too():
    """Ctrl-C (SIGINT to the `distillhub` process alone) while a helper is mid-cell: the command says
    `interrupted` with exit code 130 at once, not after the helper's cell (1000 x 100 episodes, half a minute
    or more), and leaves no helper behind."""
    from distillhub.executors.local import usable_cores

    if usable_cores() < 2:
        pytest.skip("auto runs in this process alone on one core")
    # a terminal's Ctrl-C: SIGINT handled as by default, even where this test runs in the background of a script
    # (whose children inherit SIGINT ignored, as nohup and `cmd &` leave it)
    proc = subprocess.Popen([sys.executable, "-m", "distillhub", "eval", "cartpole-2d-k3", "--dist", "lambda,xe,ortho-1,xe-1",
                             "--agents", "1000", "--episodes", "100", "--no-progress"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # noqa: PLW1509 - no threads here
    try:
        deadline, helpers = time.monotonic() + 120, []
        while not helpers and time.monotonic() < deadline and proc.poll() is None:
            helpers = [k for k in _children(proc.pid) if b"spawn_main" in Path(f"/proc/{k}/cmdline").read_bytes()]
            time.sleep(0.2)
        assert helpers, "no helper process started"
        time.sleep(8)  # the helper is up and playing a cell
        proc.send_signal(signal.SIGINT)
        sent = time.monotonic()
        _, err = proc.communicate(timeout=120)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130 and "interrupted" in err
    assert took < 15, f"the command took {took:.0f} s to stop"
    deadline = time.monotonic() + 10
    while any(Path(f"/proc/{h}").exists() and "Z" not in Path(f"/proc/{h}/stat").read_text().split()[2] for h in helpers):
        assert time.monotonic() < deadline, "a helper process outlived the interrupted command"
        time.sleep(0.2)


HELPER_BUSY_SCRIPT = """
import multiprocessing, os, sys, time

from distillhub.executors import Job, LocalExecutor


def slow_in_a_helper(marker):
    if multiprocessing.parent_process() is not None:  # a helper: say it is busy, then take two minutes
        open(marker, "w").write("busy")
        time.sleep(120)
    return 0


def fail_once_a_helper_is_busy(marker):
    deadline = time.monotonic() + 90
    while not os.path.exists(marker) and time.monotonic() < deadline:
        time.sleep(0.05)
    raise RuntimeError("this process's own job failed")


if __name__ == "__main__":
    LocalExecutor(processes="auto").run([Job(fail_once_a_helper_is_busy, (sys.argv[1],)),
                                         Job(slow_in_a_helper, (sys.argv[1],))])
"""


def test_an_error_here_while_a_helper_is_mid_job_comes_out_at_once(tmp_path):
    """This process's own job raises while a helper is two minutes into another: the error ends the
    program at once (the helper is stopped), not after the helper's job."""
    from distillhub.executors.local import usable_cores

    if usable_cores() < 2:
        pytest.skip("auto runs in this process alone on one core")
    script, marker = tmp_path / "busy.py", tmp_path / "busy"
    script.write_text(HELPER_BUSY_SCRIPT)
    start = time.monotonic()
    proc = subprocess.run([sys.executable, str(script), str(marker)], check=False, cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    took = time.monotonic() - start
    assert marker.read_text() == "busy", "no helper took the slow job"
    assert proc.returncode == 1 and "this process's own job failed" in proc.stderr
    assert took < 60, f"the program took {took:.0f} s to end: it waited for the helper's job"


def test_the_commands_evaluate_on_auto_and_workers_1_means_this_process_only():
    import argparse

    from distillhub.commands.base import executor_from

    plain = argparse.Namespace(executor=None, ray_address=None, workers=None)
    assert executor_from(plain, auto=True).processes == "auto"
    assert executor_from(plain) is None  # distill/rl seeds: one by one here unless --workers says otherwise
    assert executor_from(argparse.Namespace(executor="local", ray_address=None, workers=None), auto=True).processes == "auto"
    assert executor_from(argparse.Namespace(executor=None, ray_address=None, workers=1), auto=True).processes == 1


def test_without_ray_one_line_says_how_to_install_it():
    script = textwrap.dedent("""
        import importlib.abc, sys
        class Refuse(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] == "ray":
                    raise ImportError("No module named 'ray'")
        sys.meta_path.insert(0, Refuse())
        from distillhub.cli import main
        sys.exit(main(sys.argv[1:]))
    """)
    proc = subprocess.run([sys.executable, "-c", script, "eval", "cartpole-2d-k3", "--agents", "2", "--episodes", "2",
                           "--executor", "ray", "--no-progress"], capture_output=True, text=True, timeout=120, cwd=ROOT,
                          check=False)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'pip install "distillhub[ray]"' in lines[0], proc.stderr


# ------------------------------------------------------------------------------------------ ray
@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        yield get_executor("ray")
    finally:
        ray.shutdown()


def test_a_table_1_cell_through_ray_equals_the_local_cell_bit_for_bit(cartpole, ray_cluster):
    kwargs = {"n_learners": 100, "n_episodes": 100, "seed": 0, "max_envs": 2500}  # 4 chunks of 25 learners
    local = evaluate(cartpole, "lambda", **kwargs)
    remote = evaluate(cartpole, "lambda", **kwargs, executor=ray_cluster)
    np.testing.assert_array_equal(remote.scores, local.scores)
    assert remote.note == local.note == "protocol v2: 4 chunks of 25 learners"


def test_a_table_through_ray_equals_the_local_table(cartpole, ray_cluster):
    acrobot = load("acrobot-k4")
    kwargs = {"n_learners": 6, "n_episodes": 4, "seed": 1, "max_envs": 8, "random_agent": True}
    local = evaluate_table([cartpole, acrobot], ["lambda", "xe"], **kwargs)
    remote = evaluate_table([cartpole, acrobot], ["lambda", "xe"], **kwargs, executor=ray_cluster)
    cols = ["dataset", "distribution", "n_learners", "n_episodes", "mean", "std", "iqm", "ci_low", "ci_high", "note"]
    assert local[cols].equals(remote[cols])
    assert len(local) == 6


def _ray_workers_running(title: str) -> list[int]:
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                if (proc / "cmdline").read_bytes().split(b"\0")[0].decode().strip() == title:
                    pids.append(int(proc.name))
            except OSError:
                continue
    return pids


def test_a_worker_killed_mid_task_is_retried_and_the_cell_is_the_same(ray_cluster):
    ds = load("acrobot-k4")  # episodes of ~100 steps: each chunk runs for a second or more
    kwargs = {"n_learners": 8, "n_episodes": 10, "seed": 5, "max_envs": 20}
    local = evaluate(ds, "lambda", **kwargs)
    out: dict = {}
    worker = threading.Thread(target=lambda: out.setdefault("cell", evaluate(ds, "lambda", **kwargs, executor=ray_cluster)))
    worker.start()
    killed = None
    deadline = time.monotonic() + 120
    while killed is None and worker.is_alive() and time.monotonic() < deadline:
        running = _ray_workers_running("ray::run_chunk")
        if running:
            os.kill(running[0], signal.SIGKILL)
            killed = running[0]
        time.sleep(0.02)
    worker.join(timeout=300)
    assert killed is not None, "no Ray worker was caught running a chunk"
    np.testing.assert_array_equal(out["cell"].scores, local.scores)


@pytest.mark.slow  # ~10-25 s on 2 cores: keeps the default run under 10 minutes
def test_two_distillation_seeds_through_ray_equal_two_local_runs(tmp_path, ray_cluster):
    from distillhub.dataset import Dataset

    run_cli("distill", "cartpole", *TINY_DISTILL, "--seeds", "0,1", "--out", str(tmp_path / "local" / "cp"))
    proc = run_cli("distill", "cartpole", *TINY_DISTILL, "--seeds", "0..1", "--out", str(tmp_path / "ray" / "cp"),
                   "--executor", "ray", "--workers", "2")
    assert "over 2 seeds" in proc.stdout
    for s in (0, 1):
        a = Dataset.load(tmp_path / "local" / f"cp-s{s}" / "dataset")
        b = Dataset.load(tmp_path / "ray" / f"cp-s{s}" / "dataset")
        assert torch.equal(a.x, b.x) and torch.equal(a.y, b.y) and torch.equal(a.inner_lr, b.inner_lr)
        assert a.card.meta["results"][-1]["mean"] == b.card.meta["results"][-1]["mean"]
    seed0 = Dataset.load(tmp_path / "local" / "cp-s0" / "dataset")
    seed1 = Dataset.load(tmp_path / "local" / "cp-s1" / "dataset")
    assert not torch.equal(seed0.x, seed1.x)  # the seeds are different runs
    again = run_cli("distill", "cartpole", *TINY_DISTILL, "--seeds", "0,1", "--out", str(tmp_path / "local" / "cp"),
                    check=False)
    assert again.returncode == 2 and "pass --resume" in again.stderr


def test_seeds_run_one_by_one_and_a_runs_cell_aggregates_over_their_folders(tmp_path):
    """``--seeds`` writes one run folder per seed; a ``runs:`` cell is the mean ± std over them (Table 4's form)."""
    import json
    import statistics

    from distillhub.experiments import load_experiment, run_experiment

    proc = run_cli("rl", "cartpole", "--dims", "1", "--n-steps", "16", "--n-envs", "4", "--minibatch", "32",
                   "--epochs", "3", "--eval-every", "0", "--final-learners", "3", "--final-episodes", "2",
                   "--seeds", "0..2", "--out", str(tmp_path / "runs" / "ppo"), "--no-progress")
    means = [json.loads((tmp_path / "runs" / f"ppo-s{s}" / "run.json").read_text())["result"]["mean"] for s in range(3)]
    assert "over 3 seeds" in proc.stdout and len(set(means)) > 1
    (tmp_path / "t.yaml").write_text(
        "kind: comparison\ntitle: t\ncolumns: [RL]\nrows:\n"
        "  - {label: one, cells: {RL: {runs: runs/ppo-s*}}}\n"
        "  - {label: two, cells: {RL: {runs: [runs/ppo-s0, runs/ppo-s2]}}}\n")
    long, _ = run_experiment(load_experiment(tmp_path / "t.yaml"))
    one, two = long.set_index("dataset").loc["one"], long.set_index("dataset").loc["two"]
    assert one["mean"] == pytest.approx(statistics.fmean(means)) and one["std"] == pytest.approx(statistics.stdev(means))
    assert two["mean"] == pytest.approx((means[0] + means[2]) / 2)
    assert "over 3 ppo runs" in one["note"]
    with pytest.raises(DistillhubError, match="matches no run folder"):
        (tmp_path / "bad.yaml").write_text("kind: comparison\ntitle: t\ncolumns: [RL]\nrows:\n"
                                           "  - {label: one, cells: {RL: {runs: nowhere-*}}}\n")
        run_experiment(load_experiment(tmp_path / "bad.yaml"))


@pytest.mark.slow  # two Atari runs, each finished by a whole uncapped game of Pong: a minute or more
def test_the_atari_ladder_starts_each_level_from_the_level_above(tmp_path):
    """``--ladder 4..3``: two chained jobs; level 3's run is initialised from level 4's dataset."""
    from distillhub.dataset import Dataset

    pytest.importorskip("ale_py")
    proc = run_cli("distill", "atari", "--game", "Pong", "--k", "2", "--ladder", "4..3", "--meta-epochs", "1",
                   "--n-envs", "1", "--n-steps", "8", "--minibatch", "8", "--eval-every", "0", "--final-learners", "1",
                   "--final-episodes", "1", "--eval-max-steps", "50", "--out", str(tmp_path / "pong"), "--no-progress")
    assert "level 4:" in proc.stdout and "level 3:" in proc.stdout
    top = Dataset.load(tmp_path / "pong-l4" / "dataset")
    below = Dataset.load(tmp_path / "pong-l3" / "dataset")
    assert top.card.meta["encoder"]["level"] == 4 and below.card.meta["encoder"]["level"] == 3
    assert below.card.meta["provenance"]["initialised_from"] == str(tmp_path / "pong-l4" / "dataset")
    bad = run_cli("distill", "atari", "--game", "Pong", "--ladder", "3..4", "--out", str(tmp_path / "x"), check=False)
    assert bad.returncode == 2 and "from the top down" in bad.stderr


@pytest.mark.parametrize("argv, message", [
    (["distill", "cartpole", "--executor", "ray"], "place several runs"),
    (["rl", "cartpole", "--workers", "2"], "place several runs"),
    (["distill", "cartpole", "--seeds", "0..x"], "--seeds must be integers"),
    (["distill", "cartpole", "--seeds", "1,1"], "distinct non-negative"),
    (["distill", "atari", "--ladder", "4..0", "--seeds", "0,1"], "one or the other"),
    (["eval", "cartpole-2d-k3", "--ray-address", "auto", "--executor", "local"], "--ray-address is for --executor ray"),
])
def test_bad_scale_out_flags_get_one_line_and_exit_code_2(argv, message, tmp_path):
    proc = run_cli(*argv, "--out" if argv[0] != "eval" else "--no-progress",
                   *([str(tmp_path / "run")] if argv[0] != "eval" else []), check=False)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert len(proc.stderr.strip().splitlines()) == 1 and message in proc.stderr, proc.stderr


# ------------------------------------------------------------------------------------------ protocol v2
def test_protocol_v2_cuts_a_cell_into_fixed_chunks_that_give_the_same_bits_on_any_worker_count(cartpole):
    """Issue 38: a 60-learner cell is 3 chunks (25, 25 and 10 learners) whatever runs it; in process, on one local
    worker and on two, the scores are the same bits; a cell of at most 25 learners is what it was under v1."""
    kwargs = {"n_learners": 60, "n_episodes": 3, "seed": 4}
    here = evaluate(cartpole, "lambda", **kwargs)
    one = evaluate(cartpole, "lambda", **kwargs, executor=LocalExecutor(processes=1))
    two = evaluate(cartpole, "lambda", **kwargs, executor=LocalExecutor(processes=2))
    assert "3 chunks of 25 learners" in here.note and here.note == one.note == two.note
    np.testing.assert_array_equal(here.scores, one.scores)
    np.testing.assert_array_equal(here.scores, two.scores)
    v1 = evaluate(cartpole, "lambda", **kwargs, protocol="v1")  # one chunk of 60: its episodes draw other numbers
    assert "chunks" not in v1.note
    assert not np.array_equal(v1.scores, here.scores)
    small = {"n_learners": 25, "n_episodes": 3, "seed": 4}
    np.testing.assert_array_equal(evaluate(cartpole, "lambda", **small).scores,
                                  evaluate(cartpole, "lambda", **small, protocol="v1").scores)
    with pytest.raises(DistillhubError, match="--protocol must be one of v2, v1"):
        evaluate(cartpole, "lambda", **small, protocol="v3")


def test_protocol_v2_cell_through_ray_equals_the_cell_in_process(cartpole, ray_cluster):
    kwargs = {"n_learners": 60, "n_episodes": 3, "seed": 4}
    np.testing.assert_array_equal(evaluate(cartpole, "lambda", **kwargs, executor=ray_cluster).scores,
                                  evaluate(cartpole, "lambda", **kwargs).scores)
