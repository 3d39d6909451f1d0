"""distillhub: a registry and toolkit for distilled reinforcement-learning datasets.

>>> import distillhub as dh
>>> ds = dh.load("cartpole-2d-k3")                      # a bundled dataset
>>> trained = dh.train(my_module, ds)                    # one SGD step, any torch.nn.Module
>>> dh.score(trained, ds, episodes=20)                   # pandas DataFrame
>>> dh.evaluate(ds, ["lambda", "random-h"], n_learners=100)
>>> dh.fidelity(ds, n_archs=20, seeds=2).table()        # one-step score vs PPO ranking of architectures
>>> bench = dh.build_benchmark("eval/fidelity_gt.yaml")  # a tabular NAS benchmark from the study's cached runs
>>> dh.replay_benchmark(bench, ["random", "asha", "screen"]).markdown()  # regret against PPO compute

The names are bound on first use (PEP 562), so ``import distillhub`` (and ``distillhub --help``)
imports neither torch nor pandas.
"""

from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING, Any

from distillhub.constants import version

__version__ = version()

# public name -> (module, attribute)
_LAZY: dict[str, tuple[str, str]] = {
    "Dataset": ("distillhub.dataset", "Dataset"),
    "DistillhubError": ("distillhub.errors", "DistillhubError"),
    "EvalOptions": ("distillhub.evaluate.options", "EvalOptions"),
    "LearnerSpec": ("distillhub.learners.spec", "LearnerSpec"),
    "TabularBenchmark": ("distillhub.fidelity.nasbench.table", "TabularBenchmark"),
    "build_benchmark": ("distillhub.experiments.nasbench", "build_benchmark"),
    "evaluate_grid": ("distillhub.api", "evaluate_grid_df"),
    "get_distribution": ("distillhub.learners.distributions", "get_distribution"),
    "import_legacy": ("distillhub.api", "import_legacy"),
    "load": ("distillhub.api", "load"),
    "load_benchmark": ("distillhub.fidelity.nasbench.table", "load_benchmark"),
    "load_space": ("distillhub.learners.space", "load_space"),
    "replay_benchmark": ("distillhub.fidelity.nasbench.replay", "replay"),
    "score": ("distillhub.api", "score"),
    "train": ("distillhub.api", "train"),
}

# Public calls that share their name with a subpackage: ``dh.evaluate(ds)`` and ``distillhub.evaluate.core``,
# ``dh.fidelity(ds)`` and ``distillhub.fidelity.study``. Python's import system binds a subpackage onto its
# parent when it first loads it, whatever the parent bound that name to before, so a function here would be
# replaced by the module (or hide it) depending on import order. Instead the subpackage *is* the name, and
# becomes callable as it is bound: subpackage -> (module, function) its call delegates to.
_CALLABLE_SUBPACKAGES: dict[str, tuple[str, str]] = {
    "evaluate": ("distillhub.api", "evaluate_df"),
    "fidelity": ("distillhub.fidelity.study", "run_fidelity"),
}

__all__ = [
    "Dataset",
    "DistillhubError",
    "EvalOptions",
    "LearnerSpec",
    "TabularBenchmark",
    "__version__",
    "build_benchmark",
    "evaluate",
    "evaluate_grid",
    "fidelity",
    "get_distribution",
    "import_legacy",
    "load",
    "load_benchmark",
    "load_space",
    "replay_benchmark",
    "score",
    "train",
]


class CallablePackage(types.ModuleType):
    """A subpackage whose call is a library function (``dh.evaluate(...)`` is
    :func:`distillhub.api.evaluate_df`, ``dh.fidelity(...)`` is :func:`distillhub.fidelity.study.run_fidelity`)."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.function(*args, **kwargs)

    @property
    def function(self) -> Any:
        """The function this package's call runs."""
        module, attr = _CALLABLE_SUBPACKAGES[self.__name__.rpartition(".")[2]]
        return getattr(importlib.import_module(module), attr)


class _Package(types.ModuleType):
    def __setattr__(self, name: str, value: Any) -> None:
        # the import system's `setattr(distillhub, "evaluate", <module distillhub.evaluate>)`
        if name in _CALLABLE_SUBPACKAGES and type(value) is types.ModuleType:
            value.__class__ = CallablePackage
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def __getattr__(name: str) -> Any:
    """Import a public name's module on first use."""
    if name in _CALLABLE_SUBPACKAGES:
        return importlib.import_module(f"{__name__}.{name}")  # binds it, callable, through _Package
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    return getattr(importlib.import_module(module), attr)


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


if TYPE_CHECKING:  # what a type checker and an IDE see: the calls (the subpackages stay importable by name)
    from distillhub.api import evaluate_df as evaluate
    from distillhub.api import evaluate_grid_df as evaluate_grid
    from distillhub.api import import_legacy, load, score, train
    from distillhub.dataset import Dataset
    from distillhub.errors import DistillhubError
    from distillhub.evaluate.options import EvalOptions
    from distillhub.experiments.nasbench import build_benchmark
    from distillhub.fidelity.nasbench.replay import replay as replay_benchmark
    from distillhub.fidelity.nasbench.table import TabularBenchmark, load_benchmark
    from distillhub.fidelity.study import run_fidelity as fidelity
    from distillhub.learners.distributions import get_distribution
    from distillhub.learners.space import load_space
    from distillhub.learners.spec import LearnerSpec
