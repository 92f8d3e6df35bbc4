"""Shared fixtures. Compiled programs are cached per configuration across tests."""

from __future__ import annotations

import functools

import jax
import pytest

import overlap_jax  # noqa: F401  (sets the XLA:CPU flag before JAX initialises)
from overlap_jax import config


@functools.lru_cache(maxsize=None)
def experiment(name: str):
    """A script of ``experiments/`` imported as a module."""
    import importlib
    import pathlib
    import sys

    path = str(pathlib.Path(__file__).parents[1] / "experiments")
    if path not in sys.path:
        sys.path.insert(0, path)
    return importlib.import_module(name)


def load(*overrides: str) -> config.Config:
    return config.load(list(overrides))


@pytest.fixture(scope="session")
def cpu() -> None:
    assert jax.devices()[0].platform == "cpu"
