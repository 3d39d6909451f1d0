"""Previews: the picture a dataset card embeds (``preview.png``), drawn or copied for ``push``."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

from distillhub.artifact import CARD_FILE, PREVIEW_FILE, file_problem
from distillhub.plots.base import save_figure
from distillhub.plots.datasets import dataset_figure

Dataset = Any  # a distillhub.dataset.Dataset (a layer above)

__all__ = ["PREVIEW_ALT", "PREVIEW_FILE", "add_preview", "card_text_with_preview", "write_preview"]


PREVIEW_ALT = "preview: the dataset's instances and their labels"


def card_text_with_preview(text: str, link: str = PREVIEW_FILE) -> str:
    """A card's text with ``![...](link)`` under the body's first heading (unchanged if it has one)."""
    if f"]({link})" in text:
        return text
    end = text.find("\n---", 3) if text.startswith("---") else -1
    head, body = (text[: end + 4], text[end + 4:]) if end >= 0 else ("", text)
    image = f"![{PREVIEW_ALT}]({link})\n"
    m = re.search(r"^# .*\n", body, flags=re.MULTILINE)
    if m:
        body = body[: m.end()] + "\n" + image + body[m.end():]
    else:
        body = "\n" + image + "\n" + body.lstrip("\n")
    return head + body


def write_preview(ds: Dataset, folder: str | os.PathLike) -> Path:
    """Render ``ds`` to ``folder/preview.png`` (the picture a card embeds) and return the path."""
    return save_figure(dataset_figure(ds), Path(folder) / PREVIEW_FILE)


def add_preview(ds: Dataset, folder: str | os.PathLike, staging: str | os.PathLike) -> Path:
    """For ``push``: put ``preview.png`` into ``staging`` (``folder``'s own when it has one, else drawn
    from ``ds``) and make ``staging/README.md`` embed it, so the Hub page shows the data."""
    import shutil

    src, staging = Path(folder) / PREVIEW_FILE, Path(staging)
    if file_problem(src) is None:
        shutil.copyfile(src, staging / PREVIEW_FILE)
    else:
        write_preview(ds, staging)
    card = staging / CARD_FILE
    text = card.read_text(encoding="utf-8")
    linked = card_text_with_preview(text)
    if linked != text:
        card.write_text(linked, encoding="utf-8")
    return staging / PREVIEW_FILE
