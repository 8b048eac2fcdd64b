"""Plotting leaves the session's matplotlib backend alone and says what it draws."""

import subprocess
import sys
import textwrap

import numpy as np

KEEPS_BACKEND = textwrap.dedent("""
    import sys
    from pathlib import Path

    import matplotlib

    matplotlib.use("svg")  # not Agg, and safe without a display
    import nanogel_jax as ng
    from nanogel_jax import plotting

    out = Path(sys.argv[1])
    model = ng.make_model(2, 3)
    plotting.save(plotting.draw_sample(model, ng.init_state(model, seed=0)), out / "sample.png")
    plotting.save(plotting.sigma_b_figure([0.5, 1.0], [0.02, 0.03], [0.01, 0.02], [0.03, 0.04]),
               out / "sigma_b.png")
    plotting.plot_creep({"t_over_tau_R": [0, 1, 2], "strain": [0, 0.1, 0.15],
                              "strain_relaxed": 0.2, "strain_glassy": 0.05, "scene": "creep",
                              "energy_form": "stress_free"}, out / "creep.png")
    print("backend:", matplotlib.get_backend())
""")


def test_plots_keep_the_backend_and_write_pngs(tmp_path):
    run = subprocess.run([sys.executable, "-c", KEEPS_BACKEND, str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "backend: svg" in run.stdout, run.stdout
    for name in ("sample.png", "sigma_b.png", "creep.png"):
        png = tmp_path / name
        assert png.exists() and png.stat().st_size > 0, name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def _texts(fig):
    """Every legend entry, legend title and text annotation of a figure."""
    out = []
    for ax in fig.axes:
        out += [t.get_text() for t in ax.texts]
        legend = ax.get_legend()
        if legend is not None:
            out += [legend.get_title().get_text()] + [t.get_text() for t in legend.get_texts()]
    return out


def test_stretch_legend_names_std_band_and_sem():
    from nanogel_jax.plotting import stretch_figure

    eps = np.linspace(0, 0.2, 11)
    curve = {"strain": eps, "stress_mean": eps, "stress_std": 0.1 * eps,
             "drag_stress_mean": 0 * eps, "P_of_strain": 0 * eps + 0.8,
             "saturation_of_strain": 0 * eps + 0.5,
             "fracture_strain": np.array([0.1, 0.12, np.nan]), "fracture_strain_mean": 0.11,
             "fracture_strain_sem": 0.01, "n_fractured": 2}
    text = " ".join(_texts(stretch_figure({0.8: curve})))
    assert "band: $\\pm$ 1 std over realisations" in text
    assert "0.110 $\\pm$ 0.010 (sem)" in text and "standard error (sem)" in text
    assert "mean $\\pm$ std" not in text


def test_weibull_without_a_fit_is_annotated_and_draws_every_point():
    from nanogel_jax.analysis.weibull import fit_least_squares, fit_maximum_likelihood
    from nanogel_jax.plotting import weibull_figure

    sigma = np.array([0.01, 0.02, 0.03, 0.04, 0.05])

    def entry(k, n=8):
        k = np.asarray(k)
        return {"sigma": sigma, "p_break": k / n, "n": n,
                "maximum_likelihood": fit_maximum_likelihood(sigma, k, n),
                "least_squares": fit_least_squares(sigma, k / n)}

    for k, note in ((np.zeros(5), "no fit: none broke"), (np.full(5, 8), "no fit: all broke")):
        fig = weibull_figure({1.0: entry(k)})
        ax_p, ax_w = fig.axes
        assert any(note in t.get_text() for t in ax_p.get_legend().get_texts())
        assert any(note in t.get_text() for t in ax_w.texts)
        x = np.concatenate([line.get_xdata() for line in ax_p.lines])
        lo, hi = ax_p.get_xlim()
        assert set(sigma) <= set(x) and lo < sigma.min() and hi > sigma.max()

    fig = weibull_figure({0.5: entry([0, 1, 4, 7, 8]), 1.0: entry(np.zeros(5))})
    text = " ".join(_texts(fig))
    assert "P = 1: no fit: none broke" in text and "P = 0.5: ML" in text
    assert "binomial standard error" in text


def test_scene_figures_show_themselves_in_jupyter_without_pyplot(fresh_python):
    """A scene figure is a cell's value in a notebook: it carries its own PNG
    representation, so it shows inline even where the session never imported pyplot."""
    code = ("import sys\nfrom nanogel_jax import plotting\n"
            "fig = plotting.sigma_b_figure([0.8, 1.0], [0.55, 0.58], [0.54, 0.57], [0.56, 0.59])\n"
            "png = fig._repr_png_()\n"
            "print(png[:4] == b'\\x89PNG', len(png) > 1000, 'matplotlib.pyplot' in sys.modules)")
    assert fresh_python(code).stdout.split() == ["True", "True", "False"]
