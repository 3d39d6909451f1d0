"""``kind: https`` and ``kind: legacy``: files named by URL, downloaded or taken from a mirror folder.

An ``https`` card lists a distillhub artifact's own files; a ``legacy`` card lists the paper
authors' ``.pt`` files, which are converted (``torch.load(weights_only=True)``) on the way in.
Either way each file carries its sha256 (and size): a download is verified as it is written and
cut off once it outgrows the recorded size.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from distillhub.errors import ChecksumError, InvalidDatasetError
from distillhub.registry.sources.base import CardSource, Target
from distillhub.registry.sources.transfer import fetch_url

__all__ = ["HttpsSource", "LegacySource"]

_SHA = re.compile(r"^[0-9a-f]{64}$")


class HttpsSource(CardSource):
    """``source: {kind: https, files: [{role, url, sha256, bytes}]}``; role ``tensors`` and ``card`` name
    dataset.safetensors and README.md, any other role keeps its URL's file name."""

    kind = "https"
    required = ("files",)

    @classmethod
    def check_card(cls, src: dict[str, Any], where: str) -> None:
        super().check_card(src, where)
        files = src["files"]
        if not isinstance(files, list) or not files:
            raise InvalidDatasetError(f"{where}: field `source.files` must be a non-empty list of {{role, url, sha256}}",
                                      field="source.files")
        for i, f in enumerate(files):
            if not isinstance(f, dict):
                raise InvalidDatasetError(f"{where}: field `source.files[{i}]` must be a mapping {{role, url, sha256}}",
                                          field=f"source.files[{i}]")
            for key in ("role", "url", "sha256"):
                if key not in f:
                    raise InvalidDatasetError(f"{where}: missing required field `source.files[{i}].{key}`",
                                              field=f"source.files[{i}].{key}")
                if not isinstance(f[key], str):
                    raise InvalidDatasetError(f"{where}: field `source.files[{i}].{key}` must be a string",
                                              field=f"source.files[{i}].{key}")
            if not _SHA.match(str(f["sha256"])):
                raise InvalidDatasetError(f"{where}: field `source.files[{i}].sha256` is not a sha256 hex digest",
                                          field=f"source.files[{i}].sha256")
            size = f.get("bytes")
            if size is not None and (not isinstance(size, int) or isinstance(size, bool) or size < 0):
                raise InvalidDatasetError(f"{where}: field `source.files[{i}].bytes` must be the file's size in "
                                          f"bytes, got {size!r}", field=f"source.files[{i}].bytes")

    def fetch(self, target: Target, art: Path, *, scratch: Path, mirror: Path | None, progress: bool) -> Target:
        from distillhub.artifact import CARD_FILE, TENSORS_FILE

        for f in self.spec["files"]:
            name = {"tensors": TENSORS_FILE, "card": CARD_FILE}.get(f["role"], Path(f["url"]).name)
            fetch_url(f["url"], art / name, f["sha256"], size=f.get("bytes"), mirror=mirror, progress=progress)
        return target


class LegacySource(HttpsSource):
    """``source: {kind: legacy, files: [...]}``: the authors' files, role ``distiller`` (and ``encoder``
    for an encoder level), converted into an artifact whose card is the index card."""

    kind = "legacy"

    def fetch(self, target: Target, art: Path, *, scratch: Path, mirror: Path | None, progress: bool) -> Target:
        from distillhub.artifact import TENSORS_FILE
        from distillhub.constants import version
        from distillhub.registry.legacy import import_legacy

        files = {}
        for f in self.spec["files"]:
            dest = scratch / f"{f['role']}-{Path(f['url']).name}"
            fetch_url(f["url"], dest, f["sha256"], size=f.get("bytes"), mirror=mirror, progress=progress)
            files[f["role"]] = dest
        entry = self.entry
        if "distiller" not in files:
            raise InvalidDatasetError(f"{entry.path}: a legacy source needs a file with role `distiller`",
                                      field="source.files")
        ds = import_legacy(files["distiller"], encoder=files.get("encoder"), name=entry.name,
                           task=entry.card.meta["task"].get("name"))
        # the index card is the dataset's card; the conversion is recorded in its provenance
        card = entry.card.copy()
        card.meta.pop("source", None)
        card.meta["provenance"] = dict(card.meta["provenance"])
        card.meta["provenance"]["conversion"] = {
            "by": f"distillhub {version()} pull",
            "from": [{k: f[k] for k in ("role", "url", "sha256")} for f in self.spec["files"]],
            "loader": "torch.load(weights_only=True)",
        }
        ds.card = card
        ds.save(art)
        if ds.card.meta["sha256"] != self.pin:
            raise ChecksumError(f"{entry.name} (converted {TENSORS_FILE})", self.pin, ds.card.meta["sha256"])
        return target
