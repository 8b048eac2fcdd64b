"""Differentiable simulation: a pure rollout, gradient estimators, and optax tuning.

Modules: ``rollout`` (the traced scan with checkpointing), ``estimators`` (pathwise
replay, relaxed mean-field bonds, score function), ``differentiate`` (the entry points
re-exported here, imported on first use), ``tune`` (optax fits), ``cli``
(``nanogel tune``).
"""

from ..lazy import attach

_EXPORTS = {"ensemble_sensitivities": "differentiate", "jacobian": "differentiate",
            "value_and_grad": "differentiate", "ESTIMATORS": "estimators",
            "KINETIC": "estimators"}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = attach(__name__, _EXPORTS, globals())
