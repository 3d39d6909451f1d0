"""The dataset artifact (docs/protocol.md#the-dataset-artifact): tensors + card in a folder; load, save, validate, train.

A dataset folder holds ``dataset.safetensors`` (``x``, ``y``, ``inner_lr`` and optional extras)
and ``README.md`` (the card). Loading never executes code.
"""

from __future__ import annotations

import copy
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import torch
from safetensors import SafetensorError
from safetensors.torch import save_file

from distillhub.artifact import CARD_FILE, TENSORS_FILE, file_problem, sha256_file
from distillhub.card import (
    CARD_FORMAT,
    CITATION,
    Card,
    env_kwargs_text,
    parse_card,
    read_card_text,
    render_card,
    results_markdown,
    validate_card,
)
from distillhub.errors import DatasetNotFoundError, InvalidDatasetError, UnknownNameError
from distillhub.learners.spec import LearnerSpec
from distillhub.tasks import Task, task_from_dict

if TYPE_CHECKING:
    from distillhub.learners.protocols import Learners

_Learners = TypeVar("_Learners", bound="Learners")

__all__ = ["CARD_FILE", "TENSORS_FILE", "Dataset", "file_problem", "sha256_file"]

_REQUIRED = ("x", "y", "inner_lr")
_OPTIONAL = ("y_logstd", "obs_mean", "obs_var")


@dataclass
class Dataset:
    """A distilled dataset ``{x, y}`` with its learned ``inner_lr``, its task and its card."""

    x: torch.Tensor
    y: torch.Tensor
    inner_lr: torch.Tensor
    task: Task
    card: Card
    extras: dict[str, torch.Tensor] = field(default_factory=dict)
    path: Path | None = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_tensors(
        cls,
        x: torch.Tensor,
        y: torch.Tensor,
        inner_lr: torch.Tensor | float,
        task: Task,
        *,
        name: str,
        provenance: dict[str, Any],
        distribution: str = "lambda",
        learner_spec: str | None = None,
        version: str = "1.0.0",
        license: str = "mit",
        description: str = "",
        tags: list[str] | None = None,
        extras: dict[str, torch.Tensor] | None = None,
    ) -> Dataset:
        """A dataset from its tensors and what its card says. Every argument is checked before anything is built
        (a wrong type is a :class:`~distillhub.errors.InvalidArgumentTypeError`), and the card made of them by the
        card's own validator (:func:`~distillhub.card.validate_card`), as a card read from a file would be."""
        name = _check_from_tensors(x, y, task, name=name, provenance=provenance, distribution=distribution,
                                   learner_spec=learner_spec, version=version, license=license,
                                   description=description, tags=tags, extras=extras)
        lr = torch.tensor(_inner_lr(inner_lr, f"dataset `{name}`: inner_lr"), dtype=torch.float32)
        x = x.detach().to("cpu", torch.float32).contiguous()
        y = y.detach().to("cpu", torch.float32).contiguous()
        meta: dict[str, Any] = {
            "card_format": CARD_FORMAT,
            "name": name,
            "version": version,
            "license": license,
            "citation": CITATION,
            "description": description,
            "tags": list(tags or dict.fromkeys([task.name, task.family])),  # `list --tag atari` finds it
            "task": task.to_dict(),
            "k": int(x.shape[0]),
            "k_min": task.k_min,
            "learner": {"distribution": distribution,
                        "spec": learner_spec or task.impl.learner_description or str(LearnerSpec())},
            "encoder": {"level": 0, "architecture": None},
            "inner_optimizer": {"name": "sgd", "steps": 1, "loss": "mse", "momentum": 0.0, "lr": float(lr)},
            "provenance": provenance,
            "results": [],
        }
        task.impl.card_meta(meta, dict(extras or {}))  # e.g. Atari's encoder block, from its tensors
        validate_card(meta, source=f"dataset `{name}`")
        ds = cls(x, y, lr, task, Card(meta), dict(extras or {}))
        ds.validate()
        return ds

    # ------------------------------------------------------------------ validation
    @property
    def k(self) -> int:
        return int(self.x.shape[0])

    @property
    def name(self) -> str:
        return self.card.meta["name"]

    def tensors(self) -> dict[str, torch.Tensor]:
        return {"x": self.x, "y": self.y, "inner_lr": self.inner_lr, **self.extras}

    def validate(self) -> None:
        """Check the tensors against the task and the card; the error names the field."""
        where = f"dataset `{self.card.meta.get('name', '?')}`"
        for key, t in self.tensors().items():
            if t.dtype != torch.float32:
                raise InvalidDatasetError(f"{where}: tensor `{key}` must be float32, got {t.dtype}", field=key)
            if not torch.isfinite(t).all():
                bad = torch.isnan(t) if torch.isnan(t).any() else torch.isinf(t)
                what = "NaN" if torch.isnan(t).any() else "Inf"
                why = "; observation statistics must be finite" if key in ("obs_mean", "obs_var") else ""
                raise InvalidDatasetError(
                    f"{where}: tensor `{key}` contains {what} values ({int(bad.sum())} of {t.numel()}){why}", field=key
                )
        task = self.task
        if self.x.dim() < 1 or tuple(self.x.shape[1:]) != task.obs_shape:
            hint = task.impl.size_hint(task, self.x.shape[1]) if self.x.dim() == 2 else ""
            raise InvalidDatasetError(
                f"{where}: `x` has shape {list(self.x.shape)} but {task.label} needs "
                f"[k, {', '.join(map(str, task.obs_shape))}]{hint}",
                field="x",
            )
        if self.y.shape != (self.k, task.n_actions):
            raise InvalidDatasetError(
                f"{where}: `y` has shape {list(self.y.shape)} but {task.label} needs [{self.k}, {task.n_actions}] "
                f"(k = {self.k} instances x {task.n_actions} actions)",
                field="y",
            )
        if "y_logstd" in self.extras and tuple(self.extras["y_logstd"].shape) != (1, task.n_actions):
            raise InvalidDatasetError(
                f"{where}: `y_logstd` has shape {list(self.extras['y_logstd'].shape)} but {task.label} needs "
                f"[1, {task.n_actions}]", field="y_logstd",
            )
        for key in ("obs_mean", "obs_var"):
            stat = self.extras.get(key)
            if stat is None or tuple(stat.shape) == task.obs_shape:
                continue
            if stat.dim() == 1 and len(task.obs_shape) == 1:
                raise InvalidDatasetError(
                    f"{where}: `{key}` has {stat.numel()} values but {task.label} observes {task.obs_dim}"
                    + task.impl.size_hint(task, stat.numel()), field=key,
                )
            raise InvalidDatasetError(
                f"{where}: `{key}` has shape {list(stat.shape)} but {task.label} observes {list(task.obs_shape)}",
                field=key,
            )
        var = self.extras.get("obs_var")
        if var is not None and (var < 0).any():
            neg = (var.flatten() < 0).nonzero().flatten()
            first = int(neg[0])
            raise InvalidDatasetError(
                f"{where}: `obs_var` has {len(neg)} negative value(s) (first {float(var.flatten()[first]):.4g} "
                f"at index {first}); variances must be >= 0",
                field="obs_var",
            )
        if self.inner_lr.dim() != 0:
            raise InvalidDatasetError(f"{where}: `inner_lr` must be a scalar, got shape {list(self.inner_lr.shape)}", field="inner_lr")
        _inner_lr(self.inner_lr, f"{where}: tensor `inner_lr`")
        if self.card.meta.get("k") != self.k:
            raise InvalidDatasetError(f"{where}: card says k = {self.card.meta.get('k')} but `x` holds {self.k} instances", field="k")
        card_lr = self.card.meta["inner_optimizer"]["lr"]
        if abs(float(card_lr) - float(self.inner_lr)) > 1e-6 * max(1.0, abs(float(self.inner_lr))):
            raise InvalidDatasetError(
                f"{where}: card says inner_optimizer.lr = {card_lr} but tensor `inner_lr` is {float(self.inner_lr)}",
                field="inner_optimizer.lr",
            )
        _check_card_against_task(self, where)

    # ------------------------------------------------------------------ io
    @classmethod
    def load(cls, path: str | os.PathLike, *, verify: bool = True) -> Dataset:
        """Load an artifact folder, check its sha256 against the card, and validate it."""
        folder = Path(path)
        tensors_path, card_path = folder / TENSORS_FILE, folder / CARD_FILE
        if not folder.is_dir():
            raise DatasetNotFoundError(f"no dataset folder at {folder}", name=str(folder))
        for p in (tensors_path, card_path):
            problem = file_problem(p)
            if problem is not None:
                raise InvalidDatasetError(f"{folder} is not a dataset folder: {p.name} {problem}", field=p.name)
        card = parse_card(read_card_text(card_path), source=str(card_path))
        task = task_from_dict(card.meta["task"])
        from distillhub.limits import check_memory, format_bytes

        size = tensors_path.stat().st_size  # loading copies the file into tensors: refuse one above the limit unread
        check_memory(size, f"loading {tensors_path} ({format_bytes(size)})",
                     fix="no distilled dataset is that large; raise the limit if this one really is")
        if verify and "sha256" in card.meta:
            actual = sha256_file(tensors_path)
            if actual != card.meta["sha256"]:
                raise InvalidDatasetError(
                    f"{tensors_path}: sha256 {actual} does not match the card's {card.meta['sha256']} (file corrupt or modified)",
                    field="sha256",
                )
        tensors = _load_tensors(tensors_path, card.meta, task)
        for key in _REQUIRED:
            if key not in tensors:
                raise InvalidDatasetError(f"{tensors_path}: tensor `{key}` is missing", field=key)
        extras = {k: v for k, v in tensors.items() if k not in _REQUIRED}
        unknown = [k for k in extras if k not in _OPTIONAL and not k.startswith("encoder.")]
        if unknown:
            raise InvalidDatasetError(f"{tensors_path}: unknown tensor(s) {', '.join(unknown)}", field=unknown[0])
        ds = cls(tensors["x"], tensors["y"], tensors["inner_lr"], task, card, extras, folder)
        ds.validate()
        return ds

    def save(self, path: str | os.PathLike) -> Path:
        """Write the folder atomically: both files land together or not at all. ``path`` is a folder (made if need
        be; its ``dataset.safetensors`` and ``README.md`` are replaced); anything else there is refused first."""
        self.validate()
        folder = _save_target(path)
        folder.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
        try:
            save_file({k: v.contiguous() for k, v in self.tensors().items()}, str(tmp / TENSORS_FILE), metadata={"format": "pt"})
            self.card.meta["sha256"] = sha256_file(tmp / TENSORS_FILE)
            self.card.body = self.card.body or default_body(self)
            (tmp / CARD_FILE).write_text(render_card(self.card), encoding="utf-8")
            folder.mkdir(exist_ok=True)
            for name in (TENSORS_FILE, CARD_FILE):
                os.chmod(tmp / name, 0o644)
                os.replace(tmp / name, folder / name)
        finally:
            for p in tmp.glob("*"):
                p.unlink()
            tmp.rmdir()
        self.path = folder
        return folder

    # ------------------------------------------------------------------ training
    def train(self, learners: _Learners) -> _Learners:
        """Every learner of the batch (``LearnerBatch`` or ``CNNBatch``) after one SGD step on this
        dataset (docs/protocol.md#inner-training)."""
        from distillhub.learners.protocols import Learners

        if not isinstance(learners, Learners):  # a Module, a list, a number: one line that says what to call
            from distillhub.errors import InvalidArgumentTypeError

            raise InvalidArgumentTypeError(
                f"Dataset.train takes a batch of learners (LearnerBatch or CNNBatch), got {type(learners).__name__}; "
                "train a torch.nn.Module with Dataset.train_module or distillhub.train", argument="learners")
        dev = learners.device
        return learners.trained(self.x.to(dev), self.y.to(dev), self.inner_lr.to(dev))

    def train_module(self, module: torch.nn.Module, *, inplace: bool = False) -> torch.nn.Module:
        """Train any ``torch.nn.Module`` mapping ``[k, *obs]`` to ``[k, n_actions]`` one step.

        Returns the trained module (a copy unless ``inplace``). Uses ``torch.func`` on the
        module's parameters, so buffers and the module's own code are respected. A module that cannot
        take the dataset (its input size, output type, dtype, BatchNorm in training mode) is refused with
        one line (:class:`~distillhub.errors.InvalidModelError`).
        """
        from distillhub.learners.modules import check_module, run_module

        check_module(module, "train()")
        target = module if inplace else copy.deepcopy(module)
        params = {n: p.detach() for n, p in target.named_parameters()}
        buffers = {n: b for n, b in target.named_buffers()}
        dev = next(iter(params.values())).device if params else torch.device("cpu")
        x, y, lr = self.x.to(dev), self.y.to(dev), float(self.inner_lr)

        def loss(p: dict[str, torch.Tensor]) -> torch.Tensor:
            out = run_module(lambda v: torch.func.functional_call(target, (p, buffers), (v,)), x, None, "train()")
            if out.shape != y.shape:
                raise InvalidDatasetError(
                    f"the module maps x {list(x.shape)} to {list(out.shape)}, but the labels are {list(y.shape)}",
                    field="y",
                )
            return (out - y).pow(2).mean()

        grads = torch.func.grad(loss)(params)
        with torch.no_grad():
            for n, p in target.named_parameters():
                p.sub_(lr * grads[n])
        return target

    def add_result(self, row: dict[str, Any]) -> None:
        keep = ("distribution", "n_learners", "n_episodes", "seed", "mean", "std", "iqm", "ci_low", "ci_high", "seconds")
        self.card.meta.setdefault("results", []).append({k: _plain(row[k]) for k in keep if k in row})
        self.card.body = default_body(self)

    def plot(self, *, max_instances: int | None = None):
        """A matplotlib ``Figure`` of the instances and their labels (``distillhub.plots.dataset_figure``)."""
        from distillhub.plots import dataset_figure

        return dataset_figure(self, max_instances=max_instances)


def _check_declared_memory(path: Path, shapes: dict[str, list[int]]) -> None:
    """Refuse a file whose tensors, as its header declares them, would not fit the memory limit while they
    are loaded and checked (each float32 tensor, plus the same again for the checks' temporaries)."""
    import math

    from distillhub.limits import check_memory, format_bytes

    if not shapes:
        return
    sizes = {key: 4 * math.prod(shape) for key, shape in shapes.items()}
    key = max(sizes, key=lambda k: sizes[k])
    check_memory(2 * sum(sizes.values()), f"loading {path} (its tensor `{key}` of shape {shapes[key]} is "
                 f"{format_bytes(sizes[key])})", fix="no distilled dataset is that large; raise --memory-limit "
                 "if this one really is")


def _check_from_tensors(x: Any, y: Any, task: Any, *, name: Any, provenance: Any, tags: Any, extras: Any,
                        learner_spec: Any, **strings: Any) -> str:
    """The arguments of :meth:`Dataset.from_tensors` checked for their types; the name, without control characters
    (it is printed, stored in the card and may become a folder's name)."""
    from distillhub.errors import InvalidArgumentTypeError, strip_control

    def refuse(argument: str, want: str, got: Any) -> InvalidArgumentTypeError:
        return InvalidArgumentTypeError(f"Dataset.from_tensors: {argument} must be {want}, got {type(got).__name__}",
                                        argument=argument)

    for argument, value in (("x", x), ("y", y)):
        if not isinstance(value, torch.Tensor):
            raise refuse(argument, "a torch.Tensor", value)
    if not isinstance(task, Task):
        raise refuse("task", "a Task (distillhub.tasks.parse_task('cartpole-2d'), or a dataset's .task)", task)
    if not isinstance(name, str):
        raise refuse("name", "a string", name)
    for argument, value in strings.items():
        if not isinstance(value, str):
            raise refuse(argument, "a string", value)
    if learner_spec is not None and not isinstance(learner_spec, str):
        raise refuse("learner_spec", "a string or None", learner_spec)
    if not isinstance(provenance, dict):
        raise refuse("provenance", "a mapping such as {'kind': 'ppmo'}", provenance)
    if tags is not None and (not isinstance(tags, (list, tuple)) or not all(isinstance(t, str) for t in tags)):
        raise refuse("tags", "a list of strings", tags)
    if extras is not None and (not isinstance(extras, dict)
                               or not all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in extras.items())):
        raise refuse("extras", "a mapping of names to torch.Tensor", extras)
    return strip_control(name)


def _inner_lr(value: Any, what: str) -> float:
    """``value`` as an inner learning rate (:func:`distillhub.limits.check_inner_lr`), or the dataset error."""
    from distillhub.errors import InvalidArgumentError
    from distillhub.limits import check_inner_lr

    try:
        return check_inner_lr(value.detach() if isinstance(value, torch.Tensor) else value, what)
    except InvalidArgumentError as exc:
        raise InvalidDatasetError(str(exc), field="inner_lr") from None


def _load_tensors(path: Path, meta: dict[str, Any], task: Task) -> dict[str, torch.Tensor]:
    """The tensors of a safetensors file, after checking what its header declares (each dtype float32,
    ``x`` of ``[k, *obs]`` with the card's k and the task's observation shape) before reading any."""
    from safetensors import safe_open

    where = f"{path}: not a readable safetensors file"
    try:
        with safe_open(str(path), framework="pt") as f:
            declared = {key: f.get_slice(key) for key in f.keys()}  # noqa: SIM118 - safe_open is no dict
            for key, sl in declared.items():
                if sl.get_dtype() != "F32":
                    raise InvalidDatasetError(f"{path}: tensor `{key}` must be float32, got {sl.get_dtype()}", field=key)
            if "x" in declared:
                shape = list(declared["x"].get_shape())
                if shape[1:] != list(task.obs_shape):
                    raise InvalidDatasetError(f"{path}: `x` is declared {shape} but {task.label} needs "
                                              f"[k, {', '.join(map(str, task.obs_shape))}]", field="x")
                if shape[:1] != [meta["k"]]:
                    raise InvalidDatasetError(f"{path}: card says k = {meta['k']} but `x` holds "
                                              f"{shape[0] if shape else 0} instances", field="k")
            _check_declared_memory(path, {key: list(sl.get_shape()) for key, sl in declared.items()})
            return {key: f.get_tensor(key) for key in declared}
    except InvalidDatasetError:
        raise
    except (SafetensorError, OSError, ValueError, RuntimeError, TypeError, OverflowError) as exc:
        detail = (str(exc).splitlines() or [type(exc).__name__])[0][:200]
        raise InvalidDatasetError(f"{where} ({detail})", field=TENSORS_FILE) from None


def _check_card_against_task(ds: Dataset, where: str) -> None:
    """What the card and the tensors say must be what the task is: its name and k_min, an encoder only
    on Atari (exactly the level's layers, alpha_a's shapes), ``y_logstd`` only for continuous actions,
    observation statistics only on MuJoCo."""
    task, meta = ds.task, ds.card.meta
    card_task = meta.get("task") or {}
    if card_task.get("name", task.name) != task.name:
        raise InvalidDatasetError(f"{where}: card says task.name `{card_task['name']}` but its environment "
                                  f"({task.env_id} {task.env_kwargs or ''}) is {task.name}", field="task.name")
    if meta.get("k_min") != task.k_min:
        raise InvalidDatasetError(f"{where}: card says k_min = {meta.get('k_min')} but {task.label} has k_min "
                                  f"{task.k_min} (ceil(actions / 2) + 1)", field="k_min")
    if "y_logstd" in ds.extras and task.action_space != "continuous":
        raise InvalidDatasetError(f"{where}: tensor `y_logstd` is a log-std label for continuous actions, but "
                                  f"{task.label} has {task.n_actions} discrete actions", field="y_logstd")
    space = card_task.get("action_space") or {}
    if space.get("type", task.action_space) != task.action_space:
        raise InvalidDatasetError(f"{where}: card says task.action_space.type {space.get('type')!r} but {task.label} "
                                  f"has {task.action_space} actions", field="task.action_space.type")
    size = space.get("n") if task.action_space == "discrete" else (space.get("shape") or [None])[0]
    if size is not None and size != task.n_actions:
        raise InvalidDatasetError(f"{where}: card says {size} actions but {task.label} has {task.n_actions}",
                                  field="task.action_space")
    for key, value in (card_task.get("env_kwargs") or {}).items():  # a family may add defaults, never drop one
        if key not in task.env_kwargs or _plain_data(task.env_kwargs[key]) != _plain_data(value):
            have = f"`{key}` = {task.env_kwargs[key]!r}" if key in task.env_kwargs else f"no `{key}`"
            raise InvalidDatasetError(
                f"{where}: card field `task.env_kwargs.{key}` is {str(value)[:60]!r}, but {task.label} as distillhub "
                f"builds it has {have}: the evaluator would not run the environment the card describes",
                field=f"task.env_kwargs.{key}")
    _check_learner(meta.get("learner") or {}, task, where)
    task.impl.check_extras(ds, where)  # encoder layers, observation statistics


_SPEC_LIKE = re.compile(r"^\s*[A-Za-z_]+\s*\(")  # `mlp(...)`: a spec string, not a description such as `nature-cnn (alpha_a)`


def _check_learner(learner: dict[str, Any], task: Task, where: str) -> None:
    """The card's learner distribution is one distillhub can sample (a registered name, ``space:...``, a spec
    string, or the family's own label such as ``alpha_a``), and a spec string in it or in ``learner.spec`` is a
    learner of the task's architecture (an MLP for vector observations, the Nature CNN for Atari frames)."""
    from distillhub.errors import InvalidSpecError
    from distillhub.learners.distributions import DISTRIBUTIONS

    own = task.impl.legacy_card()
    arch = task.impl.learner_arch

    def check_spec(text: str, field: str) -> None:
        try:
            spec = LearnerSpec.parse(text)
        except InvalidSpecError as exc:
            raise InvalidDatasetError(f"{where}: card field `{field}`: {exc}", field=field) from None
        if spec.family != arch:
            raise InvalidDatasetError(f"{where}: card field `{field}` is a {spec.family} learner ({text}), but "
                                      f"{task.label}'s learners are {arch}", field=field)

    spec = learner.get("spec")
    if spec is not None and not isinstance(spec, str):
        raise InvalidDatasetError(f"{where}: card field `learner.spec` must be a learner spec or a description, got "
                                  f"{type(spec).__name__}", field="learner.spec")
    if spec and _SPEC_LIKE.match(spec):
        check_spec(spec, "learner.spec")
    dist = learner.get("distribution")
    if dist in DISTRIBUTIONS or dist == own.get("distribution") or str(dist).startswith("space:"):
        return
    if isinstance(dist, str) and _SPEC_LIKE.match(dist):
        check_spec(dist, "learner.distribution")
        return
    known = ", ".join(dict.fromkeys([*DISTRIBUTIONS, *([own["distribution"]] if own.get("distribution") else [])]))
    raise InvalidDatasetError(f"{where}: card field `learner.distribution` is {str(dist)[:60]!r}, which distillhub "
                              f"cannot sample: use one of {known}, space:NAME or a learner spec such as "
                              "mlp(L=2,h=64)", field="learner.distribution")


def _plain_data(v: Any) -> Any:
    """``v`` with tuples as lists, to compare what YAML read with what a family built."""
    if isinstance(v, (list, tuple)):
        return [_plain_data(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain_data(x) for k, x in v.items()}
    return v


def _plain(v: Any) -> Any:
    if hasattr(v, "item"):
        v = v.item()
    return round(v, 4) if isinstance(v, float) else v


def _quick_eval(family: str | None) -> str:
    from distillhub.families import get_family

    try:
        return get_family(family).quick_eval if family else ""
    except UnknownNameError:  # a card of a family this version does not know still renders
        return ""


def default_body(ds: Dataset) -> str:
    m = ds.card.meta
    prov = m["provenance"]
    quick = _quick_eval(m["task"].get("family"))
    if prov.get("kind") == "converted":
        origin = f"Converted from `{prov.get('source_url') or prov.get('source_path')}` (sha256 `{prov.get('source_sha256')}`)."
    else:
        origin = f"Distilled with {prov.get('algorithm', 'PPMO').upper()} by distillhub {prov.get('code_version', '')}."
    return (
        f"# {m['name']}\n\n"
        f"A distilled dataset of k = {m['k']} instances for `{m['task']['env_id']}`"
        f"{env_kwargs_text(m['task'].get('env_kwargs'))}: a fresh learner ({m['learner'].get('spec')}) trained "
        f"one SGD step with lr {m['inner_optimizer']['lr']:.4g} on it learns the task. {origin}\n\n"
        f"{m.get('description') or ''}\n\n"
        "## Evaluation results\n\n"
        "Mean and std across learners of each learner's mean return over its episodes (actions sampled).\n\n"
        f"{results_markdown(m.get('results') or [])}\n"
        "## Use\n\n"
        "```bash\n"
        f"distillhub eval {m['name']} --dist lambda{' ' + quick if quick else ''}\n"
        "```\n\n"
        "## Citation\n\n"
        f"```bibtex\n{m['citation']}\n```\n"
    )


def _save_target(path: Any) -> Path:
    """The folder :meth:`Dataset.save` may write, or one line saying why not: a path of another type, a file, a
    device or a FIFO where the folder belongs, or a parent that is not a folder."""
    import stat

    from distillhub.errors import DistillhubTypeError, OutputPathError

    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)):
        raise DistillhubTypeError(f"Dataset.save takes a folder path (str or os.PathLike), got {type(path).__name__}",
                                  argument="path")
    folder = Path(path)
    if not str(path).strip():
        raise OutputPathError("Dataset.save needs a folder path, got an empty string", path=str(path))
    try:
        st = folder.stat()
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise OutputPathError(f"cannot save the dataset to {folder}: {exc.strerror or exc}", path=str(folder)) from None
    if st is not None and not stat.S_ISDIR(st.st_mode):
        kind = ("a character device" if stat.S_ISCHR(st.st_mode) else "a block device" if stat.S_ISBLK(st.st_mode)
                else "a FIFO" if stat.S_ISFIFO(st.st_mode) else "a socket" if stat.S_ISSOCK(st.st_mode) else "a file")
        raise OutputPathError(f"cannot save the dataset to {folder}: it is {kind}; a dataset is a folder "
                              f"(name a new one, e.g. {folder.with_suffix('')}-dataset/)", path=str(folder))
    parent = next((q for q in folder.absolute().parents if q.exists()), None)
    if parent is not None and not parent.is_dir():
        raise OutputPathError(f"cannot save the dataset to {folder}: {parent} is a file, not a folder", path=str(folder))
    return folder
