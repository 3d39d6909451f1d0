"""The one parser of dataset names, used by every command and function that takes one.

A name is ``NAME`` or ``NAMESPACE/NAME`` (``cartpole-2d-k3``, ``rl2sl/centipede-k10``), optionally pinned with
``@VERSION`` (or an hf commit); ``hf://ORG/REPO[@REVISION]`` names a Hugging Face dataset repo. What cannot
name one dataset exactly is refused here, before any index, cache or network is consulted: an empty
version (``NAME@``, ``NAME@@``), more than one ``@``, an empty, ``.`` or ``..`` part
(``distillhub/cartpole-2d-k3/../cartpole-1d-k2``), more than one ``/``, a backslash, white space, and
control or invisible characters. ``rm NAME@`` therefore cannot act on more than the user named.
"""

from __future__ import annotations

import unicodedata
from dataclasses import dataclass

from distillhub.errors import InvalidNameError

__all__ = ["HF_SCHEME", "DatasetRef", "check_dataset_name", "parse_dataset_ref"]

HF_SCHEME = "hf://"
_MAX_PART_BYTES = 255  # a part becomes a folder name in the cache (distillhub.limits.MAX_NAME_BYTES)
_FORM = "NAME, NAMESPACE/NAME, NAME@VERSION or hf://ORG/REPO[@REVISION]"


@dataclass(frozen=True)
class DatasetRef:
    """A parsed dataset name: ``name`` without its pin (``rl2sl/cartpole-2d-k3``, ``hf://org/repo``) and
    ``revision``, the version or commit after ``@`` (None: the index's)."""

    name: str
    revision: str | None = None

    @property
    def hf(self) -> bool:
        return self.name.startswith(HF_SCHEME)

    @property
    def repo(self) -> str:
        """``org/repo`` of an ``hf://`` reference."""
        return self.name[len(HF_SCHEME):]

    @property
    def namespace(self) -> str | None:
        return None if self.hf or "/" not in self.name else self.name.split("/", 1)[0]

    @property
    def short(self) -> str:
        """The name without its namespace."""
        return self.name.rsplit("/", 1)[-1]

    def __str__(self) -> str:
        return self.name if self.revision is None else f"{self.name}@{self.revision}"


def _shown(text: str) -> str:
    return text if len(text) <= 80 else f"{text[:60]}…{text[-12:]}"


def _bad_char(text: str) -> str | None:
    """A description of the first character a name may not hold, or None."""
    for i, c in enumerate(text):
        cat = unicodedata.category(c)
        if cat[0] == "C":  # control, format (zero-width, bidi overrides, BOM), surrogate, private, unassigned
            return f"a control or invisible character (U+{ord(c):04X}) at position {i + 1}"
        if cat[0] == "Z" or c.isspace():
            return f"white space at position {i + 1}"
        if c == "\\":
            return f"a backslash at position {i + 1}"
    return None


def _check_parts(text: str, body: str, parts: list[str], what: str, fix: str) -> None:
    for part in parts:
        if not part:
            raise InvalidNameError(f"{what} `{_shown(text)}` has an empty part in `{_shown(body)}`; {fix}", name=text)
        if part in (".", ".."):
            raise InvalidNameError(f"{what} `{_shown(text)}` has a `{part}` part: a dataset name is no path; {fix}",
                                   name=text)
        if len(part.encode("utf-8", "surrogatepass")) > _MAX_PART_BYTES:
            raise InvalidNameError(f"{what} `{_shown(text)}` has a part longer than {_MAX_PART_BYTES} bytes; {fix}",
                                   name=text)


def parse_dataset_ref(text: object, *, what: str = "dataset name", pinned: bool = True) -> DatasetRef:
    """``text`` as a :class:`DatasetRef`, or :class:`~distillhub.errors.InvalidNameError` naming what is wrong
    and the form to use. ``pinned=False`` refuses an ``@VERSION`` (where a pin means nothing, e.g. a new
    dataset's name)."""
    fix = f"write {_FORM}" if pinned else "write NAME or NAMESPACE/NAME"
    if not isinstance(text, str):
        raise InvalidNameError(f"{what} must be a string such as `cartpole-2d-k3`, got {type(text).__name__}")
    if not text:
        raise InvalidNameError(f"{what} is empty; {fix}", name=text)
    bad = _bad_char(text)
    if bad is not None:
        raise InvalidNameError(f"{what} `{_shown(text)}` holds {bad}; {fix}", name=text)
    hf = text.startswith(HF_SCHEME)
    body = text[len(HF_SCHEME):] if hf else text
    if body.count("@") > 1:
        raise InvalidNameError(f"{what} `{_shown(text)}` has more than one `@`; pin one version: {fix}", name=text)
    base, at, revision = body.partition("@")
    if at and not pinned:
        raise InvalidNameError(f"{what} `{_shown(text)}` cannot carry an `@` version here; {fix}", name=text)
    if at and not revision:
        example = f"{HF_SCHEME if hf else ''}{base or 'NAME'}"
        latest, pin = ("its current revision", "REVISION") if hf else ("the index's version", "VERSION")
        raise InvalidNameError(f"{what} `{_shown(text)}` has an empty version after `@`: write {example} ({latest}) "
                               f"or {example}@{pin}", name=text)
    if not base:
        raise InvalidNameError(f"{what} `{_shown(text)}` has no name before `@`; {fix}", name=text)
    parts = base.split("/")
    if hf:
        if len(parts) != 2:
            raise InvalidNameError(f"{what} `{_shown(text)}` is not hf://ORG/REPO[@REVISION]", name=text)
    elif len(parts) > 2:
        raise InvalidNameError(f"{what} `{_shown(text)}` has {len(parts) - 1} `/`; a dataset name has at most one "
                               "(NAMESPACE/NAME)" + (" and no `..` part" if ".." in parts else "") + f"; {fix}",
                               name=text)
    elif ":" in parts[0]:
        raise InvalidNameError(f"{what} `{_shown(text)}` looks like a URL; a registry name is NAMESPACE/NAME, and an "
                               "index card names where its bytes live", name=text)
    _check_parts(text, base, parts, what, fix)
    if at:
        # an hf revision may be a branch such as refs/pr/1; a version or commit has no `/`
        _check_parts(text, revision, revision.split("/") if hf else [revision], what, fix)
        if not hf and "/" in revision:
            raise InvalidNameError(f"{what} `{_shown(text)}` has a `/` in its version `{_shown(revision)}`; {fix}",
                                   name=text)
    return DatasetRef(f"{HF_SCHEME}{base}" if hf else base, revision if at else None)


def check_dataset_name(text: object, *, what: str = "dataset name") -> str:
    """``text`` as an unpinned dataset name (``NAME`` or ``NAMESPACE/NAME``), or the one-line error."""
    ref = parse_dataset_ref(text, what=what, pinned=False)
    if ref.hf:
        raise InvalidNameError(f"{what} `{_shown(str(text))}` is a Hugging Face reference, not a dataset name; "
                               "write NAME or NAMESPACE/NAME", name=str(text))
    return ref.name
