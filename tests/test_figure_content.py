"""The figures show what the verdict says (issue 23, item 8): their content, read back from the
matplotlib objects, against the numbers they are drawn from.

* ``rms_map``: every cell carries its entry of the comparison table (the same text as
  ``comparison.md``), so ties within 10 % can be read;
* ``errors_<robot>``: two columns (same bandwidth, tuned), one row per scenario, titled and
  labelled with units; no two schemes share colour and dash pattern; nothing zero or
  non-finite is drawn on a log axis (a run starting on its reference has ‖z1(0)‖ = 0);
* the sweep heat map: axes in words and units, the predicted boundary drawn where the
  sampled-loop check puts it;
* the empirical region: the fraction converged on a second, labelled axis.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from armtrack.compare import PRESETS, Comparison, run_comparison
from armtrack.compare.figures import error_figure, positive_trace, rms_map, scheme_styles
from armtrack.compare.report import cell
from armtrack.study.boundary import boundary_positions
from armtrack.study.plots import axis_label, heat_map


@pytest.fixture(scope="module")
def rows() -> list[dict]:
    # the paper's case 2 starts on its reference (z1(0) = 0); the Kalman filter at the same
    # 30 rad/s diverges on the sampled loop (the verdict's point), tuned it does not
    study = Comparison(robots=("paper_arm",), schemes=("paper", "kalman", "backward_difference"),
                  scenarios=(PRESETS["sampled"], PRESETS["torque_limits"]), grid=(30.0, 1000.0), workers=1)  # fmt: skip
    return run_comparison(study)


def test_the_rms_map_writes_the_tables_entry_in_every_cell(rows) -> None:
    fig = rms_map(rows)
    panels = [ax for ax in fig.axes if ax.get_title()]
    assert [ax.get_title() for ax in panels] == ["paper_arm, same bandwidth", "paper_arm, tuned"]
    schemes = [t.get_text() for t in panels[0].get_yticklabels()]  # the panels share their axes
    scenarios = [t.get_text() for t in panels[1].get_xticklabels()]
    assert schemes == ["paper", "kalman", "backward_difference"] and scenarios == ["sampled", "torque_limits"]
    for ax, tuning in zip(panels, ("same_bandwidth", "tuned"), strict=True):
        texts = {(round(t.get_position()[1]), round(t.get_position()[0])): t.get_text() for t in ax.texts}
        for r in (r for r in rows if r["tuning"] == tuning):
            at = (schemes.index(r["scheme"]), scenarios.index(r["scenario"]))
            expected = cell(r) if r["status"] != "diverged" else "× " + cell(r)
            assert texts[at] == expected, (tuning, r["scheme"], r["scenario"])
            if r["status"] == "ok":  # the number itself, to three digits, as the table prints it
                assert float(texts[at]) == pytest.approx(r["rms_error"], rel=5e-3)
    diverged = [r for r in rows if r["status"] == "diverged"]
    assert diverged and all(r["scheme"] == "kalman" and r["tuning"] == "same_bandwidth" for r in diverged)


def test_the_error_figure_has_both_columns_and_no_log_zero(rows) -> None:
    fig = error_figure(rows, "paper_arm")
    axes = [ax for ax in fig.axes if ax.get_title()]
    titles = [ax.get_title() for ax in axes]
    assert titles == ["sampled, same bandwidth", "sampled, tuned", "torque_limits, same bandwidth",
                      "torque_limits, tuned"]  # fmt: skip
    assert {ax.get_ylabel() for ax in axes[::2]} == {"‖q − q_d‖ (rad)"}
    assert {ax.get_xlabel() for ax in axes[-2:]} == {"t (s)"}
    drawn = 0
    for ax in axes:
        assert ax.get_yscale() == "log"
        for line in ax.get_lines():
            y = np.asarray(line.get_ydata(), dtype=float)
            assert y.size and np.all(np.isfinite(y)) and np.all(y > 0), ax.get_title()
            drawn += 1
    # every scheme in both columns (the diverged Kalman runs too, up to their divergence)
    assert drawn >= 2 * 2 * 3
    same = axes[0]
    assert any(line.get_label() == "kalman" for line in same.get_lines())
    assert fig.legends and {t.get_text() for t in fig.legends[0].get_texts()} == {"paper", "kalman",
                                                                                 "backward_difference"}  # fmt: skip


def test_ten_schemes_differ_in_colour_and_dash_and_a_zero_start_is_dropped() -> None:
    names = ["paper", "true_velocity", "backward_difference", "dirty_derivative", "kalman", "high_gain",
             "model_based", "slotine_li", "computed_torque", "pd_gravity"]  # fmt: skip
    styles = scheme_styles(names)
    pairs = {(c, str(ls)) for c, ls, _ in styles.values()}
    assert len(pairs) == 10 and len({c for c, _, _ in styles.values()}) == 10
    assert len({str(ls) for c, ls, _ in styles.values()}) >= 4
    t, e = positive_trace([0.0, 0.1, 0.2, 0.3], [0.0, 1e-3, np.nan, 2e-3])
    assert t.tolist() == [0.1, 0.3] and e.tolist() == [1e-3, 2e-3]


def _frame():
    import pandas as pd

    rates, gains = [100.0, 1000.0, 10000.0], [1.0, 10.0]
    points = [(r, k) for k in gains for r in rates]
    rows = [{"run_id": i, "simulation.rate": r, "gains.K1": k, "seed": 0, "status": "ok",
             "rms_tracking_error": 1e-3 * k / r} for i, (r, k) in enumerate(points)]  # fmt: skip
    return pd.DataFrame(rows)


def test_the_sweep_heat_map_labels_its_axes_and_draws_the_predicted_boundary() -> None:
    pytest.importorskip("pandas")
    boundary = {1.0: 100.0, 10.0: np.sqrt(1000.0 * 10000.0)}  # on a tick, and halfway in log
    ax = heat_map(_frame(), "simulation.rate", "gains.K1", "rms_tracking_error", boundary=boundary)
    assert ax.get_xlabel() == "sampling rate (Hz)\n[simulation.rate]"
    assert ax.get_ylabel() == "K1 (N·m·s/rad)\n[gains.K1]"
    line = next(line for line in ax.get_lines() if "predicted stability boundary" in line.get_label())
    np.testing.assert_allclose(line.get_xdata(), [0.0, 1.5])
    np.testing.assert_allclose(line.get_ydata(), [0.0, 1.0])
    assert axis_label("gains.unknown") == "gains.unknown"
    # beyond the last tick: extended with the spacing of the last two ticks; not finite: NaN
    np.testing.assert_allclose(boundary_positions([10.0, 100.0], [1000.0, np.inf, 1.0]), [2.0, np.nan, -1.0])


def test_the_empirical_region_plot_labels_its_second_axis() -> None:
    from armtrack.analysis import empirical_region, plot_region
    from armtrack.gains import GainSet
    from armtrack.robot import Robot
    from armtrack.trajectories import paper_case

    robot = Robot.paper_arm()
    gains = GainSet.of(2, Lambda1=2.0, K1=30.0, L_d=30.0)
    emp = empirical_region(robot, paper_case(1), gains, distances=[0.1, 0.5], samples_per_distance=2, t_final=1.0,
                           progress=False)  # fmt: skip

    class Cert:
        max_certified_V0 = 0.5

    ax = plot_region(Cert(), emp)
    fig: Figure = ax.figure
    assert len(fig.axes) == 2
    second = fig.axes[1]
    assert "fraction" in second.get_ylabel() and "converged" in second.get_ylabel()
    assert second.get_ylim() == (-0.1, 1.1) and ax.get_ylabel() == "outcome of each sample at T"
    (line,) = second.get_lines()
    np.testing.assert_allclose(np.sort(line.get_ydata()), np.sort(emp.fraction))
