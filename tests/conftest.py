"""Shared fixtures. Compiled programs are cached per configuration across tests."""

from __future__ import annotations

import functools

import jax
import pytest

import overlap_jax  # noqa: F401  (sets the XLA:CPU flag before JAX initialises)
from overlap_jax import config


@functools.lru_cache(maxsize=None)
def load(*overrides: str) -> config.Config:
    return config.load(list(overrides))


@pytest.fixture(scope="session")
def cpu() -> None:
    assert jax.devices()[0].platform == "cpu"
