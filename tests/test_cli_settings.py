"""Settings dataclasses as command-line flags (``distill/settings.py``): a boolean field parses its value."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import pytest

from distillhub.commands.base import Parser
from distillhub.distill.settings import add_settings_arguments, parse_bool, settings_from_args


@dataclass
class _Toy:
    pooled: bool = True
    """Pool the statistics."""
    steps: int = 10
    """Steps."""


def _parse(*argv: str) -> _Toy:
    p = Parser(prog="toy")
    add_settings_arguments(p, _Toy)
    return settings_from_args(_Toy, p.parse_args(list(argv)))


@pytest.mark.parametrize(("text", "value"), [("False", False), ("false", False), ("0", False), ("no", False),
                                             ("off", False), ("True", True), ("yes", True), ("1", True), ("on", True)])
def test_bool_setting_parses_its_value(text, value):
    assert _parse("--pooled", text).pooled is value  # with type=bool, "False" was True


def test_bool_setting_default_and_help(capsys):
    assert _parse().pooled is True and _parse("--steps", "3").steps == 3
    with pytest.raises(SystemExit):
        _parse("--help")
    assert "Pool the statistics. (default: True)" in capsys.readouterr().out


def test_bool_setting_refuses_other_words(capsys):
    with pytest.raises(SystemExit) as info:
        _parse("--pooled", "maybe")
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("toy: error: argument --pooled: expected true or false, got 'maybe'")
    with pytest.raises(argparse.ArgumentTypeError):
        parse_bool("")
