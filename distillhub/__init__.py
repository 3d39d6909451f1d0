"""distillhub: a registry and toolkit for distilled reinforcement-learning datasets."""

__version__ = "0.1.0"
