"""The dataset card: YAML front matter (machine-readable) + Markdown body (human), card format 1.

:func:`parse_card` and :func:`render_card` round-trip; :func:`validate_card` checks the front
matter and names the first bad field.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

import yaml

from distillhub.errors import InvalidDatasetError

__all__ = ["Card", "parse_card", "render_card", "validate_card", "CARD_FORMAT", "CITATION"]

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
    extra: dict[str, Any] = field(default_factory=dict)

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


def parse_card(text: str, *, source: str = "card", validate: bool = True) -> Card:
    """Split ``---`` front matter from the Markdown body and parse it."""
    if not text.startswith("---"):
        raise InvalidDatasetError(f"{source}: no YAML front matter (the card must start with `---`)", field="<front matter>")
    end = text.find("\n---", 3)
    if end < 0:
        raise InvalidDatasetError(f"{source}: front matter is not closed by a `---` line", field="<front matter>")
    try:
        meta = yaml.safe_load(text[3:end])
    except yaml.YAMLError as exc:
        raise InvalidDatasetError(f"{source}: front matter is not valid YAML ({exc.__class__.__name__})", field="<front matter>") from None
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
    for r in results:
        lines.append(
            f"| {r['distribution']} | {r['n_learners']} x {r['n_episodes']} | {r['mean']:.1f} | {r['std']:.1f} "
            f"| {r['iqm']:.1f} | [{r['ci_low']:.1f}, {r['ci_high']:.1f}] | {r['seed']} |"
        )
    return "\n".join(lines) + "\n"
