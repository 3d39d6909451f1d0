"""distillhub: a registry and toolkit for distilled reinforcement-learning datasets.

>>> import distillhub as dh
>>> ds = dh.load("cartpole-2d-k3")                      # a bundled dataset
>>> trained = dh.train(my_module, ds)                    # one SGD step, any torch.nn.Module
>>> dh.score(trained, ds, episodes=20)                   # pandas DataFrame
>>> dh.evaluate(ds, ["lambda", "random-h"], n_learners=100)
>>> dh.fidelity(ds, n_archs=20, seeds=2).table()        # one-step score vs PPO ranking of architectures
"""

__version__ = "0.1.0"

from distillhub.api import evaluate_df as evaluate  # noqa: E402
from distillhub.api import evaluate_grid_df as evaluate_grid  # noqa: E402
from distillhub.api import load, score, train  # noqa: E402
from distillhub.dataset import Dataset  # noqa: E402
from distillhub.errors import DistillhubError  # noqa: E402
from distillhub.fidelity import run_fidelity as fidelity  # noqa: E402
from distillhub.learners import LearnerSpec, get_distribution  # noqa: E402
from distillhub.learners.space import load_space  # noqa: E402
from distillhub.registry.legacy import import_legacy  # noqa: E402

__all__ = ["Dataset", "DistillhubError", "LearnerSpec", "evaluate", "evaluate_grid", "fidelity", "get_distribution",
           "import_legacy", "load", "load_space", "score", "train", "__version__"]
