"""The gLSM's named choices and parameter defaults, without JAX: the ``glsm-*`` commands
build their options from here, and ``params``, ``energy``, ``dynamics`` and ``scenes``
take theirs from here (docs/model.md section 5; provenance in ``params.py``)."""

MODES = ("shear", "bulk")
ENERGY_FORMS = ("stress_free", "printed")
DEFAULT_FORM = "stress_free"
# the project's integrators (nanogel_jax/integrators) and the splitting one of verlet.py
INTEGRATOR_NAMES = ("euler", "heun", "rk4", "verlet")
DEFAULT_INTEGRATOR = "rk4"

DEFAULTS = {"c0": 100.0, "c0_star": 100.0, "K": 400.0, "tau_R": 0.1, "lambda_perp": 1.0,
            "rho0": 100.0, "H0": 1.0, "zeta": 0.0, "load": 10.0, "dt": 1e-3}
