"""Import of the paper authors' published files (``torch.save`` dicts) into distillhub artifacts.

The files are read with ``torch.load(weights_only=True)``: tensors and plain containers only,
so a file that would need to execute pickled code is refused, never run.
"""

from __future__ import annotations

import json
import os
import pickle
import warnings
import zipfile
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import torch

from distillhub.artifact import CARD_FILE, TENSORS_FILE, file_problem, sha256_file
from distillhub.card import parse_card, read_card_text
from distillhub.dataset import Dataset
from distillhub.errors import (
    DatasetNotFoundError,
    DistillhubError,
    InvalidDatasetError,
    OutputExistsError,
    UnsafeFileError,
)
from distillhub.families import get_family
from distillhub.families.atari import ATARI_ACTIONS
from distillhub.families.mujoco import MUJOCO_V4
from distillhub.registry.names import check_dataset_name
from distillhub.tasks import Task, parse_task

__all__ = ["LEGACY_SUFFIXES", "import_legacy", "known_upstream", "safe_torch_load", "save_imported"]

LEGACY_SUFFIXES = (".pt", ".pth", ".ckpt")


@cache
def _upstream_table() -> dict[str, dict[str, Any]]:
    text = resources.files("distillhub.registry").joinpath("upstream.json").read_text()
    return json.loads(text)["files"]


def known_upstream(sha256: str) -> dict[str, Any] | None:
    """The upstream path and URL of a file the paper's authors published, by its sha256."""
    return _upstream_table().get(sha256)


def safe_torch_load(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """Load a flat ``dict[str, Tensor]`` saved by ``torch.save`` without executing any code."""
    path = Path(path)
    problem = file_problem(path)
    if problem == "is missing":
        raise DatasetNotFoundError(f"no such file: {path}", name=str(path))
    if problem is not None:
        raise InvalidDatasetError(f"{path} {problem}: pass the .pt file itself", field="file")
    _check_file_memory(path)
    try:
        with warnings.catch_warnings():  # what torch says about odd storages (quantized, typed) is not for the user
            warnings.simplefilter("ignore")
            obj = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        if "global" not in str(exc).lower():  # not a refused import, just bytes that do not unpickle
            raise InvalidDatasetError(f"{path}: not a readable torch file (corrupt or not a torch.save archive)",
                                      field="file") from None
        first = str(exc).strip().splitlines()
        detail = next((line for line in first if "GLOBAL" in line or "Unsupported" in line), first[0] if first else "")
        raise UnsafeFileError(
            f"{path}: refusing to load, the file would need to execute pickled code ({detail.strip()[:160]}); "
            "only plain tensor dicts are accepted"
        ) from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError, IndexError, KeyError, TypeError,
            AttributeError) as exc:
        detail = (str(exc).splitlines() or [exc.__class__.__name__])[0][:160]
        raise InvalidDatasetError(f"{path}: not a readable torch file ({detail})", field="file") from None
    flat: dict[str, torch.Tensor] = {}

    def walk(prefix: str, node) -> None:
        if isinstance(node, torch.Tensor):
            flat[prefix] = node
        elif isinstance(node, dict) and prefix.count(".") < 4:
            for key, value in node.items():
                walk(f"{prefix}.{key}" if prefix else str(key), value)
        else:
            raise InvalidDatasetError(f"{path}: expected a (nested) dict of tensors, found {type(node).__name__} at "
                                      f"`{prefix or '<top>'}`", field=prefix or "file")

    if not isinstance(obj, dict):
        raise InvalidDatasetError(f"{path}: expected a dict of tensors, got {type(obj).__name__}", field="file")
    walk("", obj)
    for key, t in flat.items():
        _check_plain_tensor(path, key, t)
    _check_declared_size(path, flat)
    return flat


def _check_file_memory(path: Path) -> None:
    """Refuse a file that ``torch.load`` could not read within the memory limit, before it reads it: its size
    on disk, or for a zip archive (``torch.save``'s format) the sizes its members declare uncompressed."""
    from distillhub.limits import check_memory, format_bytes

    need = path.stat().st_size
    try:
        with zipfile.ZipFile(path) as zf:
            need = max(need, sum(info.file_size for info in zf.infolist()))
    except (zipfile.BadZipFile, OSError, ValueError, EOFError):
        pass  # not a zip (the old torch format) or a broken one that torch.load names below
    check_memory(need, f"reading {path} ({format_bytes(need)} of tensors)",
                 fix="no distilled dataset is that large; raise --memory-limit if this one really is")


def _check_plain_tensor(path: Path, key: str, t: torch.Tensor) -> None:
    """Only dense, real tensors that hold their values: a sparse, quantized, nested or meta tensor, or
    a complex one (whose imaginary part a conversion to float32 would silently drop), is refused."""
    kind = ("a sparse tensor" if t.layout != torch.strided else "a quantized tensor" if t.is_quantized
            else "a nested tensor" if t.is_nested else "a meta tensor (it holds no values)" if t.is_meta
            else f"complex ({t.dtype}); its imaginary part would be dropped" if t.is_complex() else None)
    if kind is not None:
        raise InvalidDatasetError(f"{path}: tensor `{key}` is {kind}; a distilled dataset holds dense real "
                                  "float32 tensors", field=key)


def _check_declared_size(path: Path, flat: dict[str, torch.Tensor]) -> None:
    """Refuse a file whose tensors would exceed the memory limit once made dense float32: a stride-0
    (``expand``-ed) tensor of a 2 KB file may stand for 64 GB. Checked before anything is copied."""
    from distillhub.limits import check_memory

    if not flat:
        return
    need = 2 * sum(t.numel() * 4 for t in flat.values())  # as float32, and the copies a conversion makes
    key = max(flat, key=lambda k: flat[k].numel())
    check_memory(need, f"{path} (its tensor `{key}` of shape {list(flat[key].shape)}, as float32)",
                 fix="no distilled dataset is that large; raise the limit if this one really is")


def _check_instances(path: Path, raw: dict[str, torch.Tensor], xk: str, yk: str, lrk: str, task: Task | None) -> None:
    """The declared sizes of ``x``, ``y`` and the inner lr, before anything is converted: ``x`` of
    ``[k, ...]`` with 1 <= k <= ``MAX_K`` (and the task's observation shape when it is given), ``y`` of
    ``[k, actions]``, one inner lr."""
    from distillhub.limits import MAX_K

    x, y, lr = raw[xk], raw[yk], raw[lrk]
    if x.dim() < 2 or y.dim() != 2:
        raise InvalidDatasetError(f"{path}: `{xk}` has shape {list(x.shape)} and `{yk}` {list(y.shape)}; expected "
                                  "[k, *observation] and [k, actions]", field=xk if x.dim() < 2 else yk)
    if not 1 <= x.shape[0] <= MAX_K:
        raise InvalidDatasetError(f"{path}: `{xk}` declares k = {x.shape[0]} instances; a distilled dataset holds "
                                  f"1 to {MAX_K}", field=xk)
    if task is not None and tuple(x.shape[1:]) != task.obs_shape:
        raise InvalidDatasetError(f"{path}: `{xk}` has shape {list(x.shape)} but {task.label} needs "
                                  f"[k, {', '.join(map(str, task.obs_shape))}]", field=xk)
    if lr.numel() != 1:
        raise InvalidDatasetError(f"{path}: `{lrk}` must be one number (the learned inner learning rate), got shape "
                                  f"{list(lr.shape)}", field=lrk)
    if lr.dtype == torch.bool:
        raise InvalidDatasetError(f"{path}: `{lrk}` is a boolean, not a learning rate", field=lrk)


def _game_from_path(path: str | None) -> str | None:
    """``Atari/SpaceInvaders/l3/...`` -> ``SpaceInvaders``; ``MuJoCo/hopper_b64_state.ckpt`` -> ``Hopper``."""
    if not path:
        return None
    parts = Path(path).parts
    if len(parts) >= 2 and parts[0] == "Atari":
        return parts[1] if parts[1] in ATARI_ACTIONS else None
    if len(parts) >= 2 and parts[0] == "MuJoCo":
        stem = parts[1].split("_")[0]
        return next((env for env in MUJOCO_V4 if env.lower() == stem), None)
    return None


def _infer_task(x: torch.Tensor, y: torch.Tensor, path: Path, hint: str | None, families=None, *,
                where: str | None = None) -> Task:
    """The task whose family recognises the shapes of an authors' file's tensors (``where`` starts a
    family's error line)."""
    from distillhub.families import families as all_families

    where = where or f"{path}: cannot infer the task from x {list(x.shape)} and y {list(y.shape)}"
    for fam in families or all_families():
        task = fam.infer_legacy_task(x, y, hint, where)
        if task is not None:
            return task
    raise InvalidDatasetError(f"{where}; pass it explicitly (--task cartpole-3d)", field="x")


# upstream encoder keys -> distillhub's: conv i of the Nature CNN is upstream key 2i (or convs.2i)
def _encoder_tensors(raw: dict[str, torch.Tensor], path: Path) -> dict[str, torch.Tensor]:
    out = {}
    for key, value in raw.items():
        stem = key.removeprefix("convs.")
        idx, _, kind = stem.partition(".")
        if not idx.isdigit() or int(idx) % 2 or int(idx) > 4 or kind not in ("weight", "bias"):
            raise InvalidDatasetError(f"{path}: unexpected encoder key `{key}` (expected 0.weight, 2.bias, convs.4.weight, ...)",
                                      field=key)
        name = f"encoder.conv{int(idx) // 2}.{kind}"
        if tuple(value.shape) != ENCODER_SHAPES[name]:  # before it is copied (it may be a stride-0 view)
            raise InvalidDatasetError(f"{path}: `{key}` has shape {list(value.shape)}, expected "
                                      f"{list(ENCODER_SHAPES[name])}", field=name)
        out[name] = value.float().contiguous()
    return out


ENCODER_SHAPES = {
    "encoder.conv0.weight": (32, 4, 8, 8), "encoder.conv0.bias": (32,),
    "encoder.conv1.weight": (64, 32, 4, 4), "encoder.conv1.bias": (64,),
    "encoder.conv2.weight": (64, 64, 3, 3), "encoder.conv2.bias": (64,),
}


def _upstream_level(upstream_path: str | None) -> int | None:
    """The encoder level of an authors' Atari file from its upstream folder (``Atari/Centipede/l3/...`` -> 3,
    ``.../fulldistill/...`` -> 0), or None where the path does not say."""
    parts = Path(upstream_path or "").parts
    if len(parts) < 4 or parts[0] != "Atari":
        return None
    if parts[2] == "fulldistill":
        return 0
    return int(parts[2][1:]) if parts[2][:1] == "l" and parts[2][1:].isdigit() else None


def _check_upstream_level(path: Path, upstream: dict[str, Any] | None, encoder: str | os.PathLike | None) -> None:
    """A file recognised by sha256 as one of the authors' encoder-level distillers needs its encoder: without
    it the set would be imported (and named) as a full distillation, which it is not; a full-distillation
    file takes none; an encoder recognised as another folder's is refused."""
    level = _upstream_level((upstream or {}).get("path"))
    if level is None or upstream is None:
        return
    folder = str(Path(upstream["path"]).parent)
    if encoder is None and level:
        pair = next((v["path"] for v in _upstream_table().values()
                     if str(Path(v["path"]).parent) == folder and Path(v["path"]).name.startswith("encoder")), None)
        fix = (f"pass its encoder with --encoder (the authors' {pair})" if pair else
               "the authors published no encoder file for it, so it cannot be imported")
        raise InvalidDatasetError(f"{path} is the authors' level-{level} distiller {upstream['path']}, distilled for "
                                  f"learners on top of a {level}-layer encoder; without that encoder it would be "
                                  f"imported as a full distillation, which it is not: {fix}", field="encoder")
    if encoder is not None and level == 0:
        raise InvalidDatasetError(f"{path} is the authors' full-distillation file {upstream['path']}; it takes no "
                                  "--encoder", field="encoder")
    if encoder is not None:
        enc_path = Path(encoder)
        if file_problem(enc_path) is None:
            enc_up = known_upstream(sha256_file(enc_path))
            if enc_up is not None and str(Path(enc_up["path"]).parent) != folder:
                raise InvalidDatasetError(f"{enc_path} is the authors' {enc_up['path']}, which does not go with "
                                          f"{upstream['path']}: pass the encoder_sd.pt of {folder}", field="encoder")


def import_legacy(
    path: str | os.PathLike,
    *,
    task: Task | str | None = None,
    k: int | None = None,
    name: str | None = None,
    source_url: str | None = None,
    encoder: str | os.PathLike | None = None,
    encoder_url: str | None = None,
) -> Dataset:
    """Convert an authors' file (N-D cart-pole, Atari with an optional encoder file, or MuJoCo
    ``*_b64_state.ckpt``) into a :class:`Dataset` (not yet saved).

    The task and k are inferred from the tensors (and, for files recognised by sha256 as the
    authors' published ones, from their upstream path) unless given; when given they are checked.
    Provenance (source path, sha256, upstream URL) is recorded in the card.
    """
    if name is not None:
        check_dataset_name(name, what="the dataset name (--name)")
    path = Path(path)
    raw = safe_torch_load(path)
    digest = sha256_file(path)
    upstream = known_upstream(digest)
    _check_upstream_level(path, upstream, encoder)
    hint = _game_from_path((upstream or {}).get("path"))
    task = parse_task(task) if isinstance(task, str) else task
    extras: dict[str, torch.Tensor] = {}
    if any(key.startswith("distiller.") for key in raw):
        need = ("distiller.x", "distiller.y_mean", "distiller.y_logstd", "distiller.inner_lr")
        missing = [key for key in need if key not in raw]
        if missing:
            raise InvalidDatasetError(f"{path}: missing tensor(s) {', '.join(missing)} of a MuJoCo distiller checkpoint",
                                      field=missing[0])
        _check_instances(path, raw, "distiller.x", "distiller.y_mean", "distiller.inner_lr", task)
        x, y = raw["distiller.x"].float(), raw["distiller.y_mean"].float()
        lr = raw["distiller.inner_lr"].float().reshape(())
        extras["y_logstd"] = raw["distiller.y_logstd"].float().reshape(1, -1).contiguous()
        task = task or _infer_task(x, y, path, hint, [get_family("mujoco")], where=str(path))  # the MuJoCo format
    else:
        missing = [key for key in ("x", "y", "inner_lr") if key not in raw]
        if missing:
            raise InvalidDatasetError(
                f"{path}: missing tensor(s) {', '.join(missing)} (found {', '.join(sorted(raw)) or 'none'}); "
                "expected a distiller file with x, y and inner_lr",
                field=missing[0],
            )
        _check_instances(path, raw, "x", "y", "inner_lr", task)
        x, y, lr = raw["x"].float(), raw["y"].float(), raw["inner_lr"].float().reshape(())
        task = task or _infer_task(x, y, path, hint, [get_family("cartpole"), get_family("atari")])
        if "gymnasium" in task.impl.pipelines:  # the authors' frames came from gymnasium's AtariPreprocessing
            task = task.impl.with_pipeline(task, "gymnasium")
    if k is not None and k != x.shape[0]:
        raise InvalidDatasetError(f"{path}: you said k = {k} but `x` holds {x.shape[0]} instances", field="k")
    url = source_url or (upstream or {}).get("url")
    k_ = int(x.shape[0])
    sources = [{"role": "distiller", "path": upstream["path"] if upstream else path.name, "url": url, "sha256": digest}]
    level = 0
    if encoder is not None:
        if not task.impl.max_encoder_level:
            raise InvalidDatasetError(f"{path}: an encoder file only goes with an Atari dataset", field="encoder")
        enc_path = Path(encoder)
        enc = _encoder_tensors(safe_torch_load(enc_path), enc_path)
        for key, value in enc.items():
            if tuple(value.shape) != ENCODER_SHAPES[key]:
                raise InvalidDatasetError(f"{enc_path}: `{key}` has shape {list(value.shape)}, expected {list(ENCODER_SHAPES[key])}",
                                          field=key)
        level = len(enc) // 2
        extras.update(enc)
        enc_digest = sha256_file(enc_path)
        enc_up = known_upstream(enc_digest)
        sources.append({"role": "encoder", "path": enc_up["path"] if enc_up else enc_path.name,
                        "url": encoder_url or (enc_up or {}).get("url"), "sha256": enc_digest})
    provenance = {
        "kind": "converted",
        "algorithm": "ppmo (authors' code)",
        "source_path": sources[0]["path"],
        "source_url": url,
        "source_sha256": digest,
        "sources": sources,
        "converted_by": "distillhub import",
    }
    card = task.impl.legacy_card()
    provenance.update(card["provenance"])
    suffix = f"-l{level}" if level else ""
    ds = Dataset.from_tensors(
        x, y, lr, task,
        name=name or (f"rl2sl/{task.name}-k{k_}{suffix}" if upstream else f"{path.stem}"),
        provenance=provenance,
        description="Published by the authors of 'Distilling Reinforcement Learning into Single-Batch Datasets' (ECAI 2025).",
        tags=[task.name, task.family, "rl2sl", "paper"],
        learner_spec=card["learner_spec"],
        distribution=card["distribution"],
        extras=extras,
    )
    if level:
        ds.card.meta["encoder"] = task.impl.encoder_block(level)
    return ds


def save_imported(ds: Dataset, out: str | os.PathLike, *, force: bool = False) -> Path:
    """Write an imported dataset to ``out``, a new or empty folder, and never over files that are not ours.

    With ``force``, a folder that already holds a distillhub dataset (its ``README.md`` parses as a
    distillhub card) gets its ``dataset.safetensors`` and ``README.md`` replaced; any other file in
    it is left alone. Anything else (a file, a folder of someone else's files) is refused.
    """
    out = Path(out)
    problem = _import_target_problem(out, force)
    if problem is not None:
        raise OutputExistsError(problem, path=str(out))
    return ds.save(out)


def _import_target_problem(out: Path, force: bool) -> str | None:
    if not (out.exists() or out.is_symlink()):
        parent = next((p for p in out.parents if p.exists() or p.is_symlink()), None)
        if parent is not None and not parent.is_dir():
            return f"cannot create {out}: {parent} is not a folder"
        return None
    if not out.is_dir():
        return f"{out} {file_problem(out) or 'is a file'}, not a folder: pass -o a new or empty folder"
    held = sorted(p.name for p in out.iterdir())
    if not held:
        return None
    listing = ", ".join(held[:3]) + (f" and {len(held) - 3} more" if len(held) > 3 else "")
    if not force:
        return (f"{out} is not empty (it holds {listing}): pass -o a new or empty folder, or --force to replace "
                "the distillhub dataset in it")
    card = out / CARD_FILE
    if file_problem(card) is not None:
        return (f"--force replaces only a distillhub dataset, and {card} {file_problem(card)}: "
                "pass -o a new or empty folder")
    try:
        parse_card(read_card_text(card), source=str(card))
    except DistillhubError:
        return (f"{card} is not a distillhub dataset card: refusing to overwrite it, even with --force; "
                "pass -o a new or empty folder")
    tensors = out / TENSORS_FILE
    if tensors.exists() or tensors.is_symlink():
        problem = file_problem(tensors)
        if problem is not None:
            return f"{tensors} {problem}: refusing to replace it, even with --force"
    return None
