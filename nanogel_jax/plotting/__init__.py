r"""Figures of nanogel_jax, one module per kind; every figure function is importable from
here (``from nanogel_jax import plotting; plotting.stretch_figure(...)``).

* ``network``: a sample's network (:func:`draw_sample`), snapshots side by side
  (:func:`snapshots_figure`) and a movie of one realisation (:func:`movie`);
* ``stretch``: stress-strain with :math:`P(\varepsilon)` and :math:`s(\varepsilon)`
  (:func:`stretch_figure`);
* ``weibull``: the Weibull probability plot with its fits (:func:`weibull_figure`) and
  :math:`\sigma_b(P)` (:func:`sigma_b_figure`);
* ``rates``: :math:`\varepsilon_b(V)` (:func:`rate_figure`);
* ``validation``: a fast setting's fracture strains against the default's, seed by
  seed (:func:`validation_figure`);
* ``glsm``: creep and stress relaxation of gel particles (:func:`plot_creep`,
  :func:`plot_relaxation`).

Every stress axis states the normalisation: right-edge network force / :math:`H_0`, in
units of :math:`\kappa` or, with ``units="bond"``, of :math:`\kappa_{bond}`; speeds are in
:math:`d/\tau` or :math:`d/\tau_{bond}` (:mod:`nanogel_jax.units`). No figure switches the
matplotlib backend (``figures``): they save headless and show inline in Jupyter.
"""

from .figures import save
from .glsm import plot_creep, plot_relaxation
from .network import draw_sample, movie, snapshots_figure
from .rates import rate_figure
from .stretch import stretch_figure
from .validation import validation_figure
from .weibull import sigma_b_figure, weibull_figure

__all__ = ["draw_sample", "movie", "plot_creep", "plot_relaxation", "rate_figure", "save",
           "sigma_b_figure", "snapshots_figure", "stretch_figure", "validation_figure",
           "weibull_figure"]
