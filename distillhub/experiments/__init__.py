"""Experiments: the table definitions in ``eval/*.yaml`` and what runs them (tables, grids, comparisons,
cost, fidelity studies). This layer sits above the evaluator, the trainers and the fidelity studies, which
it combines; nothing below imports it."""

from __future__ import annotations

from distillhub.experiments.definition import Experiment, dataset_ref, load_experiment
from distillhub.experiments.run import convergence_epoch, run_experiment, within_paper, write_results

__all__ = ["Experiment", "convergence_epoch", "dataset_ref", "load_experiment", "run_experiment", "within_paper",
           "write_results"]
