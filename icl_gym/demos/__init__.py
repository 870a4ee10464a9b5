"""Demonstrations: make (expert rollouts), import (restricted unpickler), load (checked against the task)."""

from icl_gym.demos.dataset import DemoDataset, DemoError, DemoMismatchError, load_demos, shipped_path

__all__ = ["DemoDataset", "DemoError", "DemoMismatchError", "load_demos", "shipped_path"]
