"""Differentiable simulation: a pure rollout, gradient estimators, and optax tuning.

Modules: ``rollout`` (the traced scan with checkpointing), ``estimators`` (pathwise
replay, relaxed mean-field bonds, score function), ``differentiate`` (the entry points
re-exported here, imported on first use), ``tune`` (optax fits), ``cli``
(``nanogel tune``).
"""

import importlib

_EXPORTS = {"ensemble_sensitivities": "differentiate", "jacobian": "differentiate",
            "value_and_grad": "differentiate", "ESTIMATORS": "estimators",
            "KINETIC": "estimators"}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    globals()[name] = value
    return value
