"""PPMO: Proximal Policy Meta-Optimisation of a distilled dataset (the paper's Algorithms 1 and 2).

Each meta-epoch samples a learner init from Lambda, trains it one SGD step on the dataset, rolls
the resulting policy out in the real environment, then for ``policy_epochs`` passes over shuffled
minibatches re-trains the *same* init on the *current* dataset (differentiably, through
``torch.func.grad``) and backpropagates PPO's clipped loss into ``x``, ``y`` and ``inner_lr`` (and
``y_logstd`` for continuous control, the encoder for Atari encoder rollback), while the critic
learns its value loss the ordinary way. One implementation serves every task family; what differs
lives in :mod:`distillhub.policies` (learners, action distributions, critics) and
:mod:`distillhub.envs.training` (auto-resetting environments whose state checkpoints exactly).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, cast

import torch

from distillhub.dataset import Dataset
from distillhub.distill.common import (
    EpisodeTracker,
    check_reward_settings,
    clipped_surrogate,
    collect_rollout,
    ppo_epochs,
)
from distillhub.distill.runlog import (
    PhaseClock,
    code_version,
    drive,
    hardware,
    plot_curves,
    run_settings,
    save_checkpoint,
    start,
    write_curves,
    write_run_summary,
)
from distillhub.distill.settings import PPMOSettings, check_run, field_defaults
from distillhub.envs.training import make_train_env
from distillhub.errors import DistillhubError
from distillhub.evaluate.core import evaluate
from distillhub.evaluate.cost import kshot_seconds
from distillhub.learners.distributions import get_distribution
from distillhub.limits import check_device
from distillhub.policies import (
    CNNLearner,
    DistilledData,
    EncoderCritic,
    init_encoder,
    make_critic,
    policy_for,
)
from distillhub.precision import autocast, frames_for, resolve_precision
from distillhub.tasks import Task

__all__ = ["FINAL_SEED", "SELECTION_SEED", "PPMORun", "task_of"]

SELECTION_SEED = 1234  # periodic evaluations (model selection)
INIT_NORM_COUNT = 1e6
"""Observations the running normaliser of an ``--init-from`` MuJoCo run counts its source's statistics as (500
rollouts of 10 x 200 steps): enough that the first rollouts do not move the dataset's units, few enough to adapt."""
FINAL_SEED = 0  # the card's reported evaluation, on fresh learners and episodes
BUDGET_KEYS = {"meta_epochs", "epochs", "time_budget_s", "checkpoint_every_s", "checkpoint_every", "threads",
               "final_learners", "final_episodes", "device"}
"""Settings a resumed run may change: its budgets, and where it computes (``threads``, ``device``: a checkpoint
holds CPU tensors and CPU generators, so a run started on a GPU continues on a CPU and back)."""


def task_of(settings) -> Task:
    """The task a run's settings name (``family`` plus ``dims`` / ``game`` / ``env``)."""
    from distillhub.families import get_family

    return get_family(settings.family).task_from_settings(settings)


def check_resume_settings(saved: dict[str, Any], mine: dict[str, Any], *, defaults: dict[str, Any] | None = None,
                          changeable: frozenset[str] = frozenset()) -> None:
    """Refuse a resume whose settings differ from the checkpoint's (budgets may change, and the settings in
    ``changeable``). A setting the checkpoint does not have (added to distillhub after it was written) is
    compatible at its default, ``defaults[key]``, which keeps the behaviour the checkpoint was made with."""
    defaults = defaults or {}
    diff = [k for k in mine if k not in BUDGET_KEYS and k not in changeable
            and (saved[k] != mine[k] if k in saved else k not in defaults or defaults[k] != mine[k])]
    if diff:
        raise DistillhubError(
            f"--resume: the checkpoint was made with different settings ({', '.join(diff)}); "
            "resume with the same settings or start a new --out folder"
        )


def resumed_precision(settings: Any, auto: bool, saved: dict[str, Any]) -> Any:
    """The settings a resume runs with: under ``--precision auto`` the checkpoint's precision (what auto chose
    when the run started, on whatever device that was); an explicit precision stays, for
    :func:`check_resume_settings` to compare."""
    if auto and "precision" in saved:
        return dataclasses.replace(settings, precision=saved["precision"])
    return settings


def default_name(s: PPMOSettings, task: Task) -> str:
    return task.impl.dataset_name(s, task)


class PPMORun:
    """One resumable PPMO run writing into ``out_dir`` (checkpoint, curves, final dataset).

    On ``settings.device`` live the dataset, the critic, each meta-epoch's learner and the whole
    meta-gradient; the environments, the rollout buffers and every random generator stay on the CPU,
    so the draws (learner specs and inits, resets, action uniforms, minibatch permutations) are the same
    numbers on every device. Periodic and final evaluations run on the device too (the evaluator's own
    ``device``, whose episode generator is the device's: a CUDA cell draws other episodes than a CPU one).
    """

    def __init__(self, settings: PPMOSettings, out_dir: str | Path, *, name: str | None = None) -> None:
        self.device = check_device(settings.device)  # cuda where there is none: one line, before anything runs
        self.auto_precision = settings.precision == "auto"  # chosen for this device here; a resume keeps the saved one
        self.s = dataclasses.replace(settings, precision=resolve_precision(settings.precision, self.device))
        self.task = task_of(settings)
        check_run(self.s, self.task)  # its memory estimate and dataset size, before anything is allocated
        if self.s.k <= 0:
            self.s = dataclasses.replace(self.s, k=self.task.k_min)
        level = self.s.encoder_level
        if level and not self.task.impl.max_encoder_level:
            raise DistillhubError("--encoder-level applies to Atari only (alpha_a's five layers)")
        if not 0 <= level <= 4:
            raise DistillhubError(f"--encoder-level must be 0..4 (5 would leave no learner: that is plain RL, "
                                  f"`distillhub rl atari`), got {level}")
        autocast(self.s.precision, self.device)  # an unknown precision fails here, before any environment starts
        check_reward_settings(self.s.reward_clip, self.s.reward_scale)
        self.name = name or default_name(self.s, self.task)
        self.out = Path(out_dir)
        self.dist = get_distribution(self.s.distribution)
        self.learner = policy_for(self.task, level)
        probe = {str(sp) for sp in self.dist.sample(8, torch.Generator().manual_seed(0))}
        self._learner_spec = (self.task.impl.learner_description
                              or (probe.pop() if len(probe) == 1 else self.dist.description))
        self._init_state()

    # ------------------------------------------------------------------ state
    def _initial_x(self) -> torch.Tensor:
        s, task = self.s, self.task
        if s.x_init == "normal":
            return torch.randn(s.k, *task.obs_shape, generator=self.g)
        if s.x_init != "states":
            raise DistillhubError(f"--x-init must be 'normal' or 'states', got {s.x_init!r}")
        return task.impl.initial_states(task, self.env, s.k, s.n_envs, self.g)

    def _init_state(self) -> None:
        s, task = self.s, self.task
        if s.y_init not in ("normal", "zeros"):
            raise DistillhubError(f"--y-init must be 'normal' or 'zeros', got {s.y_init!r}")
        if s.critic not in ("auto", "separate", "encoder"):
            raise DistillhubError(f"--critic must be auto, separate or encoder, got `{s.critic}`")
        source = self._init_source(s.init_from) if s.init_from else None  # refused before any emulator starts
        self.g = torch.Generator().manual_seed(s.seed)
        self.env = make_train_env(task, s.n_envs)
        x0 = self._initial_x()
        y0 = torch.randn(s.k, task.n_actions, generator=self.g)  # drawn either way: the draws after it stay put
        if s.y_init == "zeros":
            y0.zero_()
        cont = task.action_space == "continuous"
        self.data = DistilledData(
            torch.nn.Parameter(x0), torch.nn.Parameter(y0), torch.nn.Parameter(torch.tensor(float(s.inner_lr))),
            torch.nn.Parameter(torch.zeros(1, task.n_actions)) if cont else None,
            init_encoder(s.encoder_level, self.g),
        ).to(self.device)
        if source is not None:
            self._load_init(source)
        self.shared_critic = s.critic == "encoder" or (s.critic == "auto" and s.encoder_level > 0)
        if self.shared_critic and not s.encoder_level:
            raise DistillhubError("--critic encoder needs an encoder: pass --encoder-level 1..4 (or --critic separate)")
        self.critic = (EncoderCritic(self.data.encoder, s.encoder_level, self.g) if self.shared_critic else
                       make_critic(task, self.g)).to(self.device)
        # the inner lr and the labels take their own Adam rates where given (after the rest: old checkpoints load)
        own = [(p, lr) for p, lr in ((self.data.inner_lr, s.inner_lr_lr), (self.data.y, s.label_lr)) if lr]
        rest = [p for p in self.data.parameters() if all(p is not q for q, _ in own)]
        groups: list[Any] = [{"params": rest}, *({"params": [p], "lr": lr} for p, lr in own)]
        self.opt_data = torch.optim.Adam(groups, lr=s.lr, eps=s.adam_eps)
        self.opt_critic = torch.optim.Adam(self.critic.parameters(), lr=s.lr, eps=s.adam_eps)
        self.obs = self.env.reset(self.g)
        self.tracker = EpisodeTracker(s.n_envs)
        self.epoch = 0
        self.elapsed = 0.0
        self.history: list[dict[str, Any]] = []
        self.best: dict[str, Any] | None = None

    def _card_settings(self) -> dict[str, Any]:
        """The run's settings as its card records them (:func:`~distillhub.distill.runlog.run_settings`)."""
        return run_settings(self)

    def _init_source(self, ref: str) -> Dataset | dict[str, torch.Tensor]:
        """The ``--init-from`` dataset (a run folder, a dataset folder or any name ``distillhub eval`` takes),
        refused unless it is of this run's task, k and encoder depth; or, for a ``distillhub rl atari`` run
        folder, the encoder its policy's first ``encoder_level`` layers make (:meth:`_ppo_encoder`)."""
        from distillhub.registry import load_dataset

        folder = Path(ref).expanduser()
        if (folder / "checkpoint.pt").is_file() and not (folder / "dataset" / "dataset.safetensors").is_file():
            return self._ppo_encoder(folder)
        run_dataset = folder / "dataset"
        src = load_dataset(run_dataset if (run_dataset / "dataset.safetensors").is_file() else ref)
        if (src.task.env_id, src.task.env_kwargs) != (self.task.env_id, self.task.env_kwargs):
            raise DistillhubError(f"--init-from: {ref} is a dataset for {src.task.name} ({src.task.env_id}), "
                                  f"not {self.task.name} ({self.task.env_id})")
        if src.k != self.s.k:
            raise DistillhubError(f"--init-from: {ref} has k = {src.k}; pass --k {src.k}")
        level = int((src.card.meta.get("encoder") or {}).get("level") or 0)
        if level < self.s.encoder_level:
            hint = (f"start from a level-{self.s.encoder_level + 1} run's dataset" if self.s.encoder_level < 4
                    else "level 4 is the top of the ladder: start it without --init-from")
            raise DistillhubError(f"--init-from: {ref} has an encoder of {level} layer(s); a level-{self.s.encoder_level} "
                                  f"run needs at least {self.s.encoder_level} ({hint})")
        return src

    def _ppo_encoder(self, folder: Path) -> dict[str, torch.Tensor]:
        """Layers ``[0, encoder_level)`` of the alpha_a policy a ``distillhub rl atari`` run (``folder``, its
        ``checkpoint.pt``) has trained, in the distilled encoder's layout (an optional ladder start, not the
        paper's setting: its code starts an encoder at random or from an earlier distillation). Refused in one
        line, before any emulator starts, unless the run is PPO on this game with alpha_a (ReLU) and this run
        has an encoder to take."""
        from distillhub.learners.cnn import layer_shapes
        from distillhub.learners.spec import LearnerSpec

        where = f"--init-from: {folder}"
        if self.task.family != "atari":
            raise DistillhubError(f"{where} is a `distillhub rl` run folder; a {self.task.family} distillation starts "
                                  "from a dataset (a distillation's run folder, a dataset folder or a name)")
        if not self.s.encoder_level:
            raise DistillhubError(f"{where} is a `distillhub rl atari` run, whose policy gives only an encoder; a "
                                  "full distillation (--encoder-level 0) has none: pass --encoder-level 1..4")
        try:
            state = torch.load(folder / "checkpoint.pt", map_location="cpu", weights_only=True)
        except Exception as exc:  # noqa: BLE001 - any failure means the checkpoint is unusable
            raise DistillhubError(f"{where}: checkpoint.pt is unreadable ({str(exc).splitlines()[0][:120]})") from None
        saved = state.get("settings") if isinstance(state, dict) else None
        params = state.get("params") if isinstance(state, dict) else None
        if not isinstance(saved, dict) or "learner" not in saved or not isinstance(params, list):
            raise DistillhubError(f"{where}: its checkpoint.pt is not a `distillhub rl` run's (no policy and settings); "
                                  "pass a `distillhub rl atari` run folder or a dataset")
        if saved.get("family") != "atari" or str(saved.get("game")).lower() != self.s.game.lower():
            got = saved.get("game") if saved.get("family") == "atari" else f"the {saved.get('family')} family"
            raise DistillhubError(f"{where} is a run of {got}, not {self.s.game}: start from a run of the same game")
        spec = LearnerSpec.parse(str(saved["learner"]))
        shapes = [(1, *shape) if kind == "conv" else (1, shape[1], shape[0]) for kind, shape in
                  layer_shapes(self.task.n_actions)]
        got_shapes = [tuple(p.shape) for p in params[::2] if isinstance(p, torch.Tensor)]
        if (spec.family == "nature_cnn" and spec.act != "relu") or got_shapes != shapes:
            raise DistillhubError(f"{where} trained `{spec}`, not alpha_a (the Nature CNN with ReLU) on "
                                  f"{self.task.n_actions} actions; the encoder takes alpha_a's layers")
        enc: dict[str, torch.Tensor] = {}
        for i in range(self.s.encoder_level):
            name = f"conv{i}" if i < 3 else f"fc{i - 3}"
            w, b = params[2 * i][0], params[2 * i + 1][0]
            enc[f"encoder.{name}.weight"] = (w if i < 3 else w.T).float().contiguous()
            enc[f"encoder.{name}.bias"] = b.float().contiguous()
        return enc

    def _load_init(self, src: Dataset | dict[str, torch.Tensor]) -> None:
        """Start from another dataset: its x, y, inner lr (and y_logstd), and the first
        ``encoder_level`` layers of its encoder (the ladder: level l starts from level l + 1); or from a PPO
        run's encoder (:meth:`_ppo_encoder`), with x, y and the inner lr drawn as without ``--init-from``."""
        if isinstance(src, dict):
            with torch.no_grad():
                for key, value in src.items():
                    self.data.encoder[key].copy_(value)
            return
        tensors = {"x": src.x, "y": src.y, "inner_lr": src.inner_lr, **src.extras}
        tensors.setdefault("y_logstd", torch.zeros(1, self.task.n_actions))
        self.data.load(tensors)
        norm = self.env.norm  # MuJoCo: the source's x are in the units of its frozen statistics, so the running
        if norm is not None and "obs_mean" in src.extras:  # normaliser continues from them instead of from scratch
            norm.mean, norm.var = src.extras["obs_mean"].double().clone(), src.extras["obs_var"].double().clone()
            norm.count = INIT_NORM_COUNT

    def state_dict(self) -> dict[str, Any]:
        return {
            "settings": dataclasses.asdict(self.s), "name": self.name, "data": self.data.tensors(),
            "critic": self.critic.state_dict(), "opt_data": self.opt_data.state_dict(),
            "opt_critic": self.opt_critic.state_dict(), "rng": self.g.get_state(),
            "env": self.env.get_state(), "obs": self.obs.clone(),
            "tracker": self.tracker.state(), "epoch": self.epoch, "elapsed": self.elapsed,
            "history": self.history, "best": self.best,
        }

    def load_state_dict(self, st: dict[str, Any]) -> None:
        self.s = resumed_precision(self.s, self.auto_precision, st["settings"])
        check_resume_settings(st["settings"], dataclasses.asdict(self.s), defaults=field_defaults(PPMOSettings))
        self.data.load(st["data"])
        self.critic.load_state_dict(st["critic"])
        self.opt_data.load_state_dict(st["opt_data"])
        self.opt_critic.load_state_dict(st["opt_critic"])
        self.g.set_state(st["rng"])
        self.env.set_state(st["env"])
        self.obs = st["obs"].clone()
        self.tracker.load(st["tracker"])
        self.epoch, self.elapsed = st["epoch"], st["elapsed"]
        self.history, self.best = list(st["history"]), st["best"]

    @property
    def checkpoint_path(self) -> Path:
        return self.out / "checkpoint.pt"

    def checkpoint(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        save_checkpoint(self.checkpoint_path, self.state_dict())
        write_curves(self.out / "curves.csv", self.history)

    # ------------------------------------------------------------------ one meta-epoch
    def meta_epoch(self) -> dict[str, Any]:
        s, data, learner, dev = self.s, self.data, self.learner, self.device
        amp = autocast(s.precision, dev)
        clock = PhaseClock()
        spec = self.dist.sample(1, self.g)[0]
        theta0 = tuple(p.to(dev) for p in learner.init(spec, self.g))  # drawn on the CPU, as on every device
        with torch.no_grad(), amp:
            theta1 = learner.train(theta0, data, spec)

        def policy(obs: torch.Tensor):
            return learner.forward(theta1, obs, spec, data)

        def policy_value(obs: torch.Tensor):  # the shared critic: an encoder level, so a CNN learner
            cnn, critic = cast(CNNLearner, learner), cast(EncoderCritic, self.critic)
            h = cnn.encode(obs, data)
            return cnn.head(theta1, h), critic.head(h)

        with clock("t_rollout"), amp:
            roll, self.obs = collect_rollout(
                policy, self.critic, self.env, self.obs, s.n_steps, self.g, self.tracker,
                gamma=s.gamma, gae_lambda=s.gae_lambda, sample=learner.policy.sample,
                policy_value=policy_value if self.shared_critic else None, reward_clip=s.reward_clip,
                reward_scale=s.reward_scale, device=dev,
            )
        flat = roll.flat().to(dev)
        step = self._joint_update if self.shared_critic else self._update

        def update(mb: torch.Tensor) -> dict[str, torch.Tensor]:
            _, st, v_loss = step(theta0, spec, flat, mb, amp, clock)
            return {**st, "v_loss": v_loss}

        n = flat.logprobs.shape[0]
        row: dict[str, Any] = ppo_epochs(n, policy_epochs=s.policy_epochs, minibatch=s.minibatch, update=update,
                                         permutation=lambda: torch.randperm(n, generator=self.g).to(dev))
        row["inner_lr"] = float(data.inner_lr.detach())
        if data.y_logstd is not None:
            row["log_std"] = float((2.0 * data.inner_lr * data.y_logstd / data.y_logstd.numel()).mean().detach())
        row["train_return"] = self.tracker.mean
        row.update(clock.seconds)
        return row

    def _update(self, theta0, spec, flat, mb, amp, clock):
        """One minibatch: the meta-gradient of the clipped loss into the dataset, then the separate
        critic's value loss the ordinary way."""
        s, data, learner = self.s, self.data, self.learner
        obs = frames_for(flat.obs[mb], s.precision)  # gathered (and frames cast) once for the learner and the critic
        with clock("t_meta_forward"), amp:
            theta = learner.train(theta0, data, spec)
            logp, entropy = learner.policy.log_prob_entropy(learner.forward(theta, obs, spec, data), flat.actions[mb])
            loss, st = clipped_surrogate(logp.float(), flat.logprobs[mb], flat.advantages[mb], entropy.float(),
                                         clip=s.clip, ent_coef=s.ent_coef)
        with clock("t_meta_backward"):
            self.opt_data.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(data.parameters(), s.max_grad_norm)
            self.opt_data.step()
            with torch.no_grad():
                data.inner_lr.clamp_(min=s.inner_lr_min)
        with clock("t_critic"):
            with amp:
                v = self.critic(obs).squeeze(-1).float()
            v_loss = 0.5 * (v - flat.returns[mb]).pow(2).mean()
            self.opt_critic.zero_grad(set_to_none=True)
            (s.vf_coef * v_loss).backward()
            torch.nn.utils.clip_grad_norm_(self.critic.parameters(), s.max_grad_norm)
            self.opt_critic.step()
        return loss, st, v_loss

    def _joint_update(self, theta0, spec, flat, mb, amp, clock):
        """One minibatch with the encoder critic: the observations are encoded once, the policy and the
        value head read the same features, and one backward pass takes the clipped loss plus the value
        loss into the dataset (encoder included) and the value head."""
        s, data, learner = self.s, self.data, self.learner
        with clock("t_meta_forward"), amp:
            theta = learner.train(theta0, data, spec)
            h = learner.encode(flat.obs[mb], data)
            logp, entropy = learner.policy.log_prob_entropy(learner.head(theta, h), flat.actions[mb])
            loss, st = clipped_surrogate(logp.float(), flat.logprobs[mb], flat.advantages[mb], entropy.float(),
                                         clip=s.clip, ent_coef=s.ent_coef)
            v = self.critic.head(h).squeeze(-1).float()
            v_loss = 0.5 * (v - flat.returns[mb]).pow(2).mean()
        with clock("t_meta_backward"):
            self.opt_data.zero_grad(set_to_none=True)
            self.opt_critic.zero_grad(set_to_none=True)
            (loss + s.vf_coef * v_loss).backward()
            torch.nn.utils.clip_grad_norm_(data.parameters(), s.max_grad_norm)
            torch.nn.utils.clip_grad_norm_(self.critic.parameters(), s.max_grad_norm)
            self.opt_data.step()
            self.opt_critic.step()
            with torch.no_grad():
                data.inner_lr.clamp_(min=s.inner_lr_min)
        return loss, st, v_loss

    # ------------------------------------------------------------------ driver
    def _norm_stats(self) -> dict[str, torch.Tensor]:
        norm = self.env.norm  # None unless the family normalises observations (MuJoCo)
        if norm is None:
            return {}
        return {"obs_mean": norm.mean.float().clone(), "obs_var": norm.var.float().clone()}

    def current_dataset(self, tensors: dict[str, torch.Tensor] | None = None) -> Dataset:
        """The dataset as it stands (or as ``tensors``, a snapshot), with its frozen normaliser."""
        t = dict(tensors) if tensors is not None else {**self.data.tensors(), **self._norm_stats()}
        x, y, lr = t.pop("x"), t.pop("y"), t.pop("inner_lr")
        ds = Dataset.from_tensors(
            x, y, lr, self.task, name=self.name, distribution=self.s.distribution, learner_spec=self._learner_spec,
            provenance={"kind": "distilled", "algorithm": "ppmo"}, extras=t,
        )
        if self.s.encoder_level:
            ds.card.meta["encoder"] = self.task.impl.encoder_block(self.s.encoder_level)
        if "obs_mean" in t:
            ds.card.meta["observation_normalisation"] = {
                "kind": "frozen running mean/variance from distillation", "clip": 10.0, "epsilon": 1e-8}
        return ds

    def _evaluate(self, ds: Dataset, n: int, m: int, seed: int, *, fast: bool = False):
        """The evaluator's cell on ``ds``. ``fast`` (periodic model selection on Atari): played through
        ale-py's C++ emulators in bfloat16, several times faster than the card's gymnasium pipeline, with
        the same frames except right after a reset, in the run's precision (bfloat16 only where it is fast);
        the card's result always uses the card's pipeline, in float32."""
        extra: dict[str, Any] = {**self.task.impl.fast_play, "precision": self.s.precision} if fast else {}
        return evaluate(ds, self.s.distribution, n_learners=n, n_episodes=m, seed=seed, device=self.device,
                        max_steps=(self.s.eval_max_steps or None) if fast else None, **extra)

    def periodic_eval(self) -> float:
        snapshot = {**self.data.tensors(), **self._norm_stats()}
        score = float(self._evaluate(self.current_dataset(snapshot), self.s.eval_learners, self.s.eval_episodes,
                                     SELECTION_SEED, fast=True).scores.mean())
        if self.best is None or score >= self.best["score"]:
            self.best = {"score": score, "epoch": self.epoch, "tensors": snapshot, "elapsed": self.elapsed}
        return score

    def run(self, *, resume: bool = False, progress: bool = True) -> Dataset:
        threads = torch.get_num_threads()  # start() sets the run's own; a notebook gets its setting back
        start(self, resume=resume)
        try:
            drive(self, total=self.s.meta_epochs, desc=f"PPMO {self.name}", counter="meta_epoch", step=self.meta_epoch,
                  evaluate=self.periodic_eval, progress=progress,
                  postfix=lambda row: {"ret": f"{row['train_return']:.0f}", "lr": f"{row['inner_lr']:.3g}",
                                       "best": f"{self.best['score']:.0f}" if self.best else "-"})
            return self.finish()
        finally:
            self.env.close()
            torch.set_num_threads(threads)

    def finish(self) -> Dataset:
        """Evaluate the last dataset too, pick the best, score it and save the artifact."""
        if self.epoch and (not self.history or "eval_score" not in self.history[-1]):
            self.periodic_eval()
        best = self.best or {"tensors": {**self.data.tensors(), **self._norm_stats()}, "epoch": self.epoch,
                             "score": math.nan, "elapsed": self.elapsed}
        ds = self.current_dataset(best["tensors"])
        ds.card.meta["provenance"] = {
            "kind": "distilled", "algorithm": "ppmo", "meta_epochs": self.epoch, "selected_meta_epoch": best["epoch"],
            "selection": f"best periodic {self.s.eval_learners}x{self.s.eval_episodes} evaluation (seed {SELECTION_SEED})",
            "seed": self.s.seed, "wall_time_s": round(self.elapsed, 1), "selected_at_s": round(best["elapsed"], 1),
            "hardware": hardware(self.device), "code_version": code_version(), "settings": self._card_settings(),
        }
        if self.s.init_from:
            ds.card.meta["provenance"]["initialised_from"] = self.s.init_from
            folder = Path(self.s.init_from).expanduser()
            if (folder / "checkpoint.pt").is_file() and not (folder / "dataset" / "dataset.safetensors").is_file():
                ds.card.meta["provenance"]["encoder_from"] = ("a `distillhub rl atari` run's alpha_a policy, its first "
                                                              f"{self.s.encoder_level} layers (not the paper's setting)")
        ds.card.meta["description"] = (
            f"Distilled by distillhub's PPMO on {self.task.env_id} for the `{self.s.distribution}` learner distribution"
            + (f", above a distilled encoder of {self.s.encoder_level} layer(s)." if self.s.encoder_level else ".")
        )
        res = self._evaluate(ds, self.s.final_learners, self.s.final_episodes, FINAL_SEED)
        ds.add_result(res.row())
        ds.save(self.out / "dataset")
        write_curves(self.out / "curves.csv", self.history)
        plot_curves(self.out / "curves.png", self.history, x="meta_epoch", title=f"PPMO {self.name}")
        write_run_summary(self, algorithm="ppmo", result=res.row(), datapoints=self.s.k, device=self.device, extra={
            "name": self.name, "encoder_level": self.s.encoder_level, "selected_meta_epoch": best["epoch"],
            "kshot_seconds_per_learner": kshot_seconds(ds, self.s.distribution, device=self.device)})
        return ds
