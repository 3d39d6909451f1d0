"""The dataset card: YAML front matter (machine-readable) + Markdown body (human), card format 1.

:func:`parse_card` and :func:`render_card` round-trip; :func:`validate_card` checks the front
matter and names the first bad field.
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass
from typing import Any

import yaml

from distillhub.errors import InvalidDatasetError

__all__ = ["CARD_FORMAT", "CITATION", "Card", "card_summary", "format_fidelity_block", "parse_card", "read_card_text", "render_card", "validate_card"]

CARD_FORMAT = 1

CITATION = (
    "@inproceedings{wilhelm2025distilling,\n"
    "  title={Distilling Reinforcement Learning into Single-Batch Datasets},\n"
    "  author={Wilhelm, Connor and Ventura, Dan},\n"
    "  booktitle={European Conference on Artificial Intelligence (ECAI)},\n"
    "  year={2025}\n"
    "}"
)

# field -> (types, required)
_SCHEMA: dict[str, tuple[tuple[type, ...], bool]] = {
    "card_format": ((int,), True),
    "name": ((str,), True),
    "version": ((str,), True),
    "license": ((str,), True),
    "citation": ((str,), True),
    "task": ((dict,), True),
    "k": ((int,), True),
    "k_min": ((int,), True),
    "learner": ((dict,), True),
    "encoder": ((dict,), True),
    "inner_optimizer": ((dict,), True),
    "provenance": ((dict,), True),
    "sha256": ((str,), False),
    "results": ((list,), False),
    "tags": ((list,), False),
    "description": ((str,), False),
}


@dataclass
class Card:
    """A dataset card: ``meta`` is the front matter, ``body`` the Markdown below it."""

    meta: dict[str, Any]
    body: str = ""

    def copy(self) -> Card:
        return Card(copy.deepcopy(self.meta), self.body)

    @property
    def name(self) -> str:
        return self.meta["name"]


def validate_card(meta: Any, *, source: str = "card") -> None:
    """Raise :class:`InvalidDatasetError` naming the first missing or mistyped field."""
    if not isinstance(meta, dict):
        raise InvalidDatasetError(f"{source}: front matter must be a YAML mapping", field="<front matter>")
    for key, (types, required) in _SCHEMA.items():
        if key not in meta:
            if required:
                raise InvalidDatasetError(f"{source}: missing required field `{key}`", field=key)
            continue
        if not isinstance(meta[key], types) or (types == (int,) and isinstance(meta[key], bool)):
            names = " or ".join(t.__name__ for t in types)
            raise InvalidDatasetError(
                f"{source}: field `{key}` must be {names}, got {type(meta[key]).__name__}", field=key
            )
    if meta["card_format"] != CARD_FORMAT:
        raise InvalidDatasetError(
            f"{source}: card_format {meta['card_format']} is not supported (this distillhub reads {CARD_FORMAT}); upgrade distillhub",
            field="card_format",
        )
    if meta["k"] < 1:
        raise InvalidDatasetError(f"{source}: field `k` must be >= 1, got {meta['k']}", field="k")
    lr = meta["inner_optimizer"].get("lr")
    if not isinstance(lr, (int, float)) or isinstance(lr, bool):
        raise InvalidDatasetError(f"{source}: field `inner_optimizer.lr` must be a number", field="inner_optimizer.lr")
    for sub in ("env_id", "observation_shape", "action_space"):
        if sub not in meta["task"]:
            raise InvalidDatasetError(f"{source}: missing required field `task.{sub}`", field=f"task.{sub}")
    if "distribution" not in meta["learner"]:
        raise InvalidDatasetError(f"{source}: missing required field `learner.distribution`", field="learner.distribution")
    if "level" not in meta["encoder"]:
        raise InvalidDatasetError(f"{source}: missing required field `encoder.level`", field="encoder.level")
    if "kind" not in meta["provenance"]:
        raise InvalidDatasetError(f"{source}: missing required field `provenance.kind`", field="provenance.kind")
    _check_fields(meta, source)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_fields(meta: dict[str, Any], source: str) -> None:
    """The nested fields' types and ranges (everything that reads a card relies on these), and what
    the evaluator implements: one plain SGD step on the MSE, an encoder of at most 4 layers."""
    from distillhub.limits import MAX_INNER_LR, MAX_K, MAX_NAME_BYTES

    def bad(field: str, want: str, got: Any) -> InvalidDatasetError:
        shown = repr(got) if isinstance(got, (int, float, str)) and len(repr(got)) < 60 else type(got).__name__
        return InvalidDatasetError(f"{source}: field `{field}` must be {want}, got {shown}", field=field)

    name = meta["name"]
    if not name.strip() or "\0" in name or any(len(p.encode("utf-8", "surrogateescape")) > MAX_NAME_BYTES
                                                for p in name.split("/")):
        raise bad("name", f"a non-empty name whose parts have at most {MAX_NAME_BYTES} bytes", name)
    if meta["k"] > MAX_K:
        raise bad("k", f"at most {MAX_K} (a distilled dataset is one small batch)", meta["k"])
    if meta["k_min"] < 1:
        raise bad("k_min", "an integer >= 1", meta["k_min"])
    task = meta["task"]
    for key, types in (("env_id", (str,)), ("name", (str,)), ("preprocessing", (str,))):
        if key in task and not isinstance(task[key], types):
            raise bad(f"task.{key}", "a string", task[key])
    kwargs = task.get("env_kwargs")
    if kwargs is not None and not isinstance(kwargs, dict):
        raise bad("task.env_kwargs", "a mapping (e.g. {dims: 2}) or null", kwargs)
    if kwargs and "dims" in kwargs and not (_is_int(kwargs["dims"]) and kwargs["dims"] >= 1):
        raise bad("task.env_kwargs.dims", "an integer >= 1", kwargs["dims"])
    shape = task["observation_shape"]
    if not (isinstance(shape, list) and 1 <= len(shape) <= 3 and all(_is_int(s) and s >= 1 for s in shape)):
        raise bad("task.observation_shape", "a list of 1 to 3 positive integers, e.g. [8] or [4, 84, 84]", shape)
    space = task["action_space"]
    if not isinstance(space, dict):
        raise bad("task.action_space", "a mapping such as {type: discrete, n: 4}", space)
    if space.get("type") not in ("discrete", "continuous"):
        raise bad("task.action_space.type", "discrete or continuous", space.get("type"))
    if space["type"] == "discrete" and not (_is_int(space.get("n")) and space["n"] >= 1):
        raise bad("task.action_space.n", "a positive integer", space.get("n"))
    if space["type"] == "continuous" and not (isinstance(space.get("shape"), list) and len(space["shape"]) == 1
                                              and _is_int(space["shape"][0]) and space["shape"][0] >= 1):
        raise bad("task.action_space.shape", "a list of one positive integer, e.g. [3]", space.get("shape"))
    if not isinstance(meta["learner"]["distribution"], str):
        raise bad("learner.distribution", "a string", meta["learner"]["distribution"])
    level = meta["encoder"]["level"]
    if not (_is_int(level) and 0 <= level <= 4):
        raise bad("encoder.level", "an integer from 0 (full distillation) to 4 (alpha_a's layers [0, 4) frozen)", level)
    opt = meta["inner_optimizer"]
    if not (_is_number(opt["lr"]) and 0 < opt["lr"] <= MAX_INNER_LR):
        raise bad("inner_optimizer.lr", f"a finite number in (0, {MAX_INNER_LR:g}] (the learned inner learning rate)",
                  opt["lr"])
    for key, want in (("name", "sgd"), ("steps", 1), ("loss", "mse"), ("momentum", 0.0)):
        if key in opt and not (opt[key] == want and type(opt[key]) is not bool):
            raise InvalidDatasetError(
                f"{source}: field `inner_optimizer.{key}` is {opt[key]!r}, but distillhub trains learners with one "
                "plain SGD step on the MSE (docs/protocol.md#inner-training: name sgd, steps 1, loss mse, momentum 0); a dataset "
                "distilled for another inner optimiser would be scored wrongly", field=f"inner_optimizer.{key}")
    if not isinstance(meta["provenance"]["kind"], str):
        raise bad("provenance.kind", "a string", meta["provenance"]["kind"])
    if "tags" in meta and not all(isinstance(t, str) for t in meta["tags"]):
        raise bad("tags", "a list of strings", meta["tags"])
    for i, r in enumerate(meta.get("results") or []):
        if not isinstance(r, dict):
            raise bad(f"results[{i}]", "a mapping", r)
        for key in ("mean", "std", "iqm", "ci_low", "ci_high"):
            if key in r and not (r[key] is None or isinstance(r[key], (int, float)) and not isinstance(r[key], bool)):
                raise bad(f"results[{i}].{key}", "a number", r[key])
        for key in ("n_learners", "n_episodes", "seed"):
            if key in r and not _is_int(r[key]):
                raise bad(f"results[{i}].{key}", "an integer", r[key])


def _card_error(message: str) -> InvalidDatasetError:
    return InvalidDatasetError(message, field="<front matter>")


def read_card_text(path: str | os.PathLike, *, source: str | None = None) -> str:
    """The text of the card file ``path``, read within the bounds of :mod:`distillhub.safeload` (a regular
    UTF-8 file of at most :data:`~distillhub.limits.MAX_TEXT_BYTES`; a FIFO or a device is refused unread)."""
    from distillhub.safeload import read_text

    return read_text(path, what=source or str(path), kind="dataset card",
                     error=lambda m: InvalidDatasetError(m, field="README.md"))


def parse_card(text: str, *, source: str = "card", validate: bool = True) -> Card:
    """Split ``---`` front matter from the Markdown body and parse it, within the size, depth and value
    bounds of :func:`distillhub.safeload.load_yaml` (a card larger than 1 MiB is refused unparsed)."""
    from distillhub.limits import MAX_TEXT_BYTES, format_bytes
    from distillhub.safeload import load_yaml

    if not isinstance(text, str):
        raise _card_error(f"{source}: expected the card's text, got {type(text).__name__}")
    if len(text) > MAX_TEXT_BYTES or len(text.encode("utf-8", "surrogatepass")) > MAX_TEXT_BYTES:
        raise _card_error(f"{source} is larger than any dataset card (at most {format_bytes(MAX_TEXT_BYTES)}): "
                          "is it the right file?")
    text = text.removeprefix("\ufeff")  # a byte-order mark some editors write
    if not text.startswith("---"):
        raise InvalidDatasetError(f"{source}: no YAML front matter (the card must start with `---`)", field="<front matter>")
    end = text.find("\n---", 3)
    if end < 0:
        raise InvalidDatasetError(f"{source}: front matter is not closed by a `---` line", field="<front matter>")
    meta = load_yaml(text[3:end], where=f"{source}: front matter", kind="card's front matter", error=_card_error)
    body = text[end + 4 :].lstrip("\n")
    if validate:
        validate_card(meta, source=source)
    return Card(meta, body)


def render_card(card: Card) -> str:
    front = yaml.safe_dump(card.meta, sort_keys=False, allow_unicode=True, width=100)
    return f"---\n{front}---\n\n{card.body.rstrip()}\n"


def results_markdown(results: list[dict[str, Any]]) -> str:
    """The card body's results table."""
    if not results:
        return "_No evaluation results yet._\n"
    lines = [
        "| distribution | learners x episodes | mean | std | IQM | 95% CI of mean | seed |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    def num(v: Any) -> str:  # a card may leave a statistic out (or record NaN: no learner could act)
        return f"{v:.1f}" if isinstance(v, (int, float)) and not isinstance(v, bool) else "—"

    for r in results:
        lines.append(
            f"| {r.get('distribution', '?')} | {r.get('n_learners', '?')} x {r.get('n_episodes', '?')} "
            f"| {num(r.get('mean'))} | {num(r.get('std'))} | {num(r.get('iqm'))} "
            f"| [{num(r.get('ci_low'))}, {num(r.get('ci_high'))}] | {r.get('seed', '?')} |"
        )
    return "\n".join(lines) + "\n"


def env_kwargs_text(kwargs: dict[str, Any] | None) -> str:
    """A task's ``env_kwargs`` as a card prints them after the env id: `` (dims=2, pipeline=gymnasium)``, or
    nothing when there are none."""
    return f" ({', '.join(f'{k}={v}' for k, v in kwargs.items())})" if kwargs else ""


def card_summary(meta: dict[str, Any], body: str = "", *, cached_path: str | None = None) -> str:
    """A registered dataset's card as ``distillhub show`` prints it: name, version and license; task; k,
    encoder level, inner lr and learner; where its bytes come from (``meta["source"]``, the index's) with
    their sha256; whether it is cached (``cached_path``); its provenance; then the Markdown ``body``."""
    m, src = meta, meta["source"]
    lines = [
        f"{m['name']}  (version {m['version']}, {m['license']})",
        (f"task: {m['task']['env_id']}{env_kwargs_text(m['task'].get('env_kwargs'))}  obs {m['task']['observation_shape']}  "
         f"actions {m['task']['action_space']}"),
        (f"k = {m['k']} (k_min {m['k_min']}), encoder level {m['encoder'].get('level', 0)}, "
         f"inner lr {m['inner_optimizer']['lr']:.4g}, learner {m['learner'].get('distribution')}"),
        f"source: {src['kind']}  sha256 {m['sha256']}",
        *(f"  {f['role']}: {f['url']}\n    sha256 {f['sha256']}" for f in src.get("files") or []),
        f"cached: {cached_path or 'no (distillhub pull ' + m['name'] + ')'}",
        "provenance:\n  " + yaml.safe_dump(m["provenance"], sort_keys=False, width=100).replace("\n", "\n  ").rstrip(),
        "",
        body.rstrip(),
    ]
    return "\n".join(lines)


def format_fidelity_block(block: Any) -> str:
    """A card's ``fidelity`` block (:func:`distillhub.fidelity.fidelity_card_block`'s shape) as the few lines ``distillhub show`` prints;
    a hand-written block with fields missing or of other types prints what it has."""
    if not isinstance(block, dict):
        return f"fidelity: {block!r}"

    def get(d: Any, *path: str) -> Any:
        for key in path:
            d = d.get(key) if isinstance(d, dict) else None
        return d

    def num(v: Any, digits: int = 2) -> str:
        return f"{v:.{digits}f}" if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else "—"

    found = block.get("ground_truth")
    gt: dict[str, Any] = found if isinstance(found, dict) else {}
    rho, ci = get(block, "spearman", "value"), get(block, "spearman", "ci")
    interval = f" [{num(ci[0])}, {num(ci[1])}]" if isinstance(ci, list) and len(ci) == 2 else ""
    head = f"fidelity ({block.get('study', 'a study')}): "
    trusted = gt.get("trusted")
    if trusted is False:
        head += (f"ground truth too noisy to rank (noise ceiling {num(gt.get('noise_ceiling'))} < "
                 f"{num(gt.get('min_ceiling'), 1)}): no rho of it is a result")
    else:
        head += (f"one-step Spearman rho {num(rho)}{interval}, partial | params {num(block.get('partial_spearman'))}, "
                 f"top-1 {num(get(block, 'top_k', 'top1_pct_of_best'), 0)}% of best")
    lines = [head]
    if gt:
        steps, share = gt.get("ppo_steps"), gt.get("share_above_random")
        budget = f"{steps:,} steps" if isinstance(steps, int) and not isinstance(steps, bool) else "? steps"
        pct = num(100 * share, 0) if isinstance(share, (int, float)) and not isinstance(share, bool) else "—"
        lines.append(f"  ground truth: PPO {budget} x {gt.get('seeds', '?')} seeds on {gt.get('task', '?')} "
                     f"({gt.get('protocol', '?')}), returns {num(get(gt, 'return', 'min'), 0)} to "
                     f"{num(get(gt, 'return', 'max'), 0)} (median {num(get(gt, 'return', 'median'), 0)}), {pct}% above "
                     f"the random agent ({num(gt.get('random_agent'), 1)}), noise ceiling {num(gt.get('noise_ceiling'))}")
    if gt.get("noise_ceiling_auc") is not None or block.get("spearman_auc") is not None:
        lines.append(f"  learning-curve area (how fast PPO learns): one-step rho {num(block.get('spearman_auc'))}, "
                     f"noise ceiling {num(gt.get('noise_ceiling_auc'))}")
    best = block.get("best_proxy")
    if isinstance(best, dict) and best.get("name"):
        against = f" against the {best['target']}" if isinstance(best.get("target"), str) else ""
        lines.append(f"  best proxy{against}: {best['name']} (rho {num(best.get('spearman'))}, partial | params "
                     f"{num(best.get('partial_spearman'))})")
    return "\n".join(lines)
