"""optuav.report.figures: what each figure draws (the plotted data, the panels, the titles),
the choice plot_result makes from a result, and save's format check."""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

import optuav  # noqa: E402
from optuav import OptuavError  # noqa: E402
from optuav.cost import centre_trajectory  # noqa: E402
from optuav.report import figures  # noqa: E402


@pytest.fixture(scope="module")
def ex1():
    return optuav.build_map(optuav.load_scenario("models/example1.toml"))


def _ex3_table():
    """A table shaped like optuav.report.experiments.example3's: 2 snrs x 2 iterations x 3 states."""
    rows = []
    for snr in (20.0, 10.0):
        for it in (1, 2):
            for state in range(3):
                rows.append({"snr": snr, "iteration": it, "state": state, "J_0": 10 * it + state, "J_1": 20 * it + state,
                             "global": 100.0 + it + state + snr, "mean_noisy": 200.0 + it, "optimum": 50.0 + state})
    return pd.DataFrame(rows)


def test_example3_convergence_plots_the_means_per_iteration():
    df = _ex3_table()
    fig = figures.plot_example3_convergence(df)
    ax = fig.axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    g = lines["greedy paths (no noise), trained at snr 20 dB"]
    # mean over the three states of global = 100 + it + 1 + 20
    np.testing.assert_allclose(g.get_ydata(), [122.0, 123.0])
    est = lines["UAVs' estimated J̃_i (mean), snr 10 dB"]
    np.testing.assert_allclose(est.get_ydata(), [(10 + 20) / 2 + 1, (20 + 40) / 2 + 1])  # mean of J_0, J_1 over states
    np.testing.assert_allclose(lines["certified optimum (milp)"].get_ydata(), [51.0, 51.0])  # mean optimum over states
    assert "3 initial states" in ax.get_ylabel()


def test_example3_costs_one_panel_per_uav_and_the_team_per_snr():
    fig = figures.plot_example3_costs(_ex3_table())
    assert len(fig.axes) == 2 * 3  # rows: snr 20, 10; columns: J_0, J_1, global
    titles = [a.get_title() for a in fig.axes]
    assert titles[0] == "UAV 0: estimated J̃, snr 20 dB" and titles[5] == "team: true J of the greedy paths, snr 10 dB"
    star = fig.axes[1].get_lines()[1]  # UAV 1, iteration 2, snr 20
    np.testing.assert_allclose(star.get_ydata(), [40.0, 41.0, 42.0])
    assert {t.get_text() for t in fig.legends[0].get_texts()} == {"iteration 1", "iteration 2", "certified optimum (milp)"}


def test_plot_result_picks_paths_iterations_or_equilibria(ex1, tmp_path):
    one = optuav.solve(ex1, "full-info")
    fig = figures.plot_result(ex1, one, tmp_path / "one.png")
    assert len(fig.axes) == 1 and "J = 837.5" in fig.axes[0].get_title() and (tmp_path / "one.png").stat().st_size > 0
    it = optuav.solve(ex1, "partial-info", seed=0)
    fig = figures.plot_result(ex1, it)
    shown = [a for a in fig.axes if a.get_visible() and a.get_title()]
    assert len(shown) == min(len(it.history), 6) and shown[0].get_title().startswith("iteration 1")
    eq = optuav.solve(ex1, "full-info", equilibria="all")
    fig = figures.plot_result(ex1, eq)
    titles = [a.get_title() for a in fig.axes if a.get_title()]
    assert titles[0].startswith("equilibrium 1/5: J = 837.547") and titles[0].endswith("(best)")


def test_plot_paths_draws_each_uav_and_the_centre(ex1):
    P = np.array([[1, 2, 5, 7, 8, 11], [25, 22, 20, 19, 17, 13], [4, 31, 30, 23, 11, 14]])
    fig, axes = figures.new_figure()
    figures.plot_paths(ex1, P, axes[0, 0])
    ax = axes[0, 0]
    centre = centre_trajectory(ex1, P)
    xs = [tuple(np.round(ln.get_xdata(), 9)) for ln in ax.get_lines()]
    for row in P:
        assert tuple(np.round(ex1.pos[row, 0], 9)) in xs
    assert tuple(np.round(np.asarray(centre)[:, 0], 9)) in xs


def test_save_refuses_an_unknown_format(tmp_path):
    fig, _ = figures.new_figure()
    with pytest.raises(OptuavError, match=r"x\.bmp: unsupported figure format '\.bmp'"):
        figures.save(fig, tmp_path / "x.bmp")
    with pytest.raises(OptuavError, match="'\\(none\\)'"):
        figures.save(fig, tmp_path / "noext")
    assert figures.save(fig, tmp_path / "x.svg").read_text().lstrip().startswith("<?xml")
