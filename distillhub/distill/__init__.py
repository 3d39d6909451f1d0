"""Distillation: PPMO (the paper's meta-learning of a dataset), the PPO baseline, their run folders and settings."""
