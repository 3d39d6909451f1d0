"""``import distillhub`` is cheap, and the public calls that share a name with a subpackage
(``dh.evaluate`` and :mod:`distillhub.evaluate`, ``dh.fidelity`` and :mod:`distillhub.fidelity`) work
in every import order. Each case runs in a fresh interpreter: import order is per process."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# Makes the heavy dependencies unimportable, as on a machine without them.
BLOCK = """
import sys
class _Blocked:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {"torch", "scipy", "pandas"}:
            raise ImportError(f"{name} is blocked in this test")
sys.meta_path.insert(0, _Blocked())
"""


def _python(code: str) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], check=False, capture_output=True, text=True,
                          cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


EVALUATE = """
    df = dh.evaluate("cartpole-2d-k3", ["lambda"], n_learners=2, n_episodes=1, max_steps=5)
    assert list(df["distribution"]) == ["lambda"] and list(df["n_learners"]) == [2], df
"""

ORDERS = {
    "package-then-core": "import distillhub as dh\nimport distillhub.evaluate.core as core\n" + EVALUATE,
    "core-then-package": "import distillhub.evaluate.core as core\nimport distillhub as dh\n" + EVALUATE,
    "call-then-core": "import distillhub as dh\n" + EVALUATE + "import distillhub.evaluate.core as core\n",
    "from-import": "from distillhub import evaluate\nimport distillhub as dh\nassert dh.evaluate is evaluate\n"
                   "import distillhub.evaluate.core as core\n" + EVALUATE,
    "tables-first": "from distillhub.evaluate.tables import evaluate_table\nimport distillhub as dh\n"
                    "import distillhub.evaluate.core as core\n" + EVALUATE,
}


# one order in the default run; the others (15-25 s each: a fresh interpreter evaluating) with -m slow
@pytest.mark.parametrize("order", [o if o == "from-import" else pytest.param(o, marks=pytest.mark.slow) for o in ORDERS])
def test_evaluate_is_callable_and_a_package_in_any_order(order):
    body = "\n".join(line.strip() for line in ORDERS[order].splitlines())
    _python(body + textwrap.dedent("""
        import distillhub
        assert distillhub.evaluate.core is core and dh.evaluate.core.evaluate is core.evaluate
        assert callable(distillhub.evaluate) and distillhub.evaluate.evaluate is core.evaluate
        from distillhub.api import evaluate_df
        assert dh.evaluate.function is evaluate_df
    """))


@pytest.mark.parametrize("first", ["package", "study"])
def test_fidelity_is_callable_and_a_package_in_either_order(first):
    imports = ["import distillhub as dh", "import distillhub.fidelity.study as study"]
    _python("\n".join(imports if first == "package" else imports[::-1]) + textwrap.dedent("""
        import distillhub.fidelity.metrics
        assert callable(dh.fidelity) and dh.fidelity.function is study.run_fidelity
        assert dh.fidelity.study is study and dh.fidelity.metrics.rank_metrics
        assert dh.fidelity.run_fidelity is study.run_fidelity
    """))


def test_import_distillhub_and_help_need_no_torch_scipy_or_pandas():
    proc = _python(BLOCK + textwrap.dedent("""
        import io, contextlib
        import distillhub as dh
        assert dh.__version__ and "evaluate" in dir(dh)
        from distillhub.cli import main
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            try:
                main(["--help"])
            except SystemExit as exc:
                assert exc.code == 0, exc.code
        from distillhub.evaluate.options import EvalOptions
        EvalOptions(n_learners=3).cell_kwargs()
        print(out.getvalue())
    """))
    assert "Distilled reinforcement-learning datasets" in proc.stdout and "fidelity" in proc.stdout


def test_public_names_resolve():
    proc = _python("""
        import distillhub as dh
        for name in dh.__all__:
            assert getattr(dh, name) is not None, name
        print(sorted(dh.__all__))
        try:
            dh.no_such_name
        except AttributeError as exc:
            print(exc)
    """)
    assert "has no attribute 'no_such_name'" in proc.stdout
