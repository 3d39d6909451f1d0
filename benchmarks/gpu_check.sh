#!/usr/bin/env bash
# GPU readiness check (issue 13): a Table 1 cell, Centipede play rates, k-shot training and PPMO meta-epoch
# seconds on one device, as one table (benchmarks/gpu_check.py says what each row measures).
#
#   bash benchmarks/gpu_check.sh                  # on cuda: under 8 minutes on one GPU
#   bash benchmarks/gpu_check.sh --device cpu --tiny   # toy sizes, about a minute on a CPU (CI runs this)
#
# Options: --device cpu|cuda|cuda:N (default cuda), --tiny, --atari DIR (an Atari dataset folder, when the
# mirror DISTILLHUB_MIRROR with rl2sl/centipede-k10 is not there), --pipeline, --play-steps, --threads.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"  # small tensors: one thread, as the runs and the evaluator
exec python benchmarks/gpu_check.py "$@"
