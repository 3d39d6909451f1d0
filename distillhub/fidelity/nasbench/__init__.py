"""A tabular NAS benchmark for RL, built from a fidelity study's cached ground truth, and replays of search
strategies on it at no training cost.

- :mod:`.table`: :class:`TabularBenchmark` (N architectures x S seeds: PPO scores, learning curves, seconds, and
  the study's proxies), its folder (``nasbench.safetensors`` and a ``README.md`` card with its sha256), and
  :func:`benchmark_from_result`, which builds one from a study's result and the ground-truth cache;
- :mod:`.strategies`: random search, successive halving / ASHA / Hyperband on the PPO curves (Optuna's
  pruners), proxy screening then PPO on the top m, and Optuna TPE on the proxy then PPO on its top m;
- :mod:`.replay`: :func:`replay`, regret against PPO compute over replay seeds, as tables, a picture and files.

``distillhub nasbench build STUDY.yaml -o DIR`` (:func:`distillhub.experiments.nasbench.build_benchmark`, which
reads a study's saved results) and ``distillhub nasbench replay DIR``.
"""

from distillhub.fidelity.nasbench.replay import (
    DEFAULT_STRATEGIES,
    ReplayResult,
    ReplaySettings,
    make_strategies,
    replay,
)
from distillhub.fidelity.nasbench.strategies import STRATEGIES, TPE, Halving, RandomSearch, Screen, Strategy, Trajectory
from distillhub.fidelity.nasbench.table import (
    BENCHMARK_FILE,
    REGRET,
    TabularBenchmark,
    benchmark_from_result,
    load_benchmark,
    proxy_cost,
)

__all__ = ["BENCHMARK_FILE", "DEFAULT_STRATEGIES", "REGRET", "STRATEGIES", "TPE", "Halving", "RandomSearch",
           "ReplayResult", "ReplaySettings", "Screen", "Strategy", "TabularBenchmark", "Trajectory",
           "benchmark_from_result", "load_benchmark", "make_strategies", "proxy_cost", "replay"]
