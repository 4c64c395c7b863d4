"""interpolated_settling_time (issue 30): the paper's settling count with its band crossings
located between samples, so an optimiser's finite differences see a slope, not steps."""

from __future__ import annotations

import numpy as np
import pytest

import formation
from formation.engine.numpy_engine import run
from formation.plugins.smooth_settling import band_share

SMOOTH = ["metrics=[{kind: interpolated-settling}]"]
FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
GA = [91.9202, 1.5019, 82.4238, 14.4036, 34.2422, 409.6430]


def test_the_share_of_an_interval_outside_the_band():
    before = np.array([1.0, 0.0, 1.0, 0.0, 0.3, np.nan])
    after = np.array([1.0, 0.0, 0.0, 1.0, 0.1, 0.0])
    np.testing.assert_allclose(band_share(before, after, 0.5), [1.0, 0.0, 0.5, 0.5, 0.0, 1.0])
    assert band_share(np.array([0.9]), np.array([0.4]), 0.5)[0] == pytest.approx(0.8)


@pytest.mark.parametrize("design", [FMINCON, GA, [20, 30, 50, 20, 30, 50]])
def test_it_tracks_the_papers_staircase_within_a_step(design):
    result = formation.simulate(formation.load_scenario("paper", overrides=SMOOTH), design)
    staircase, smooth = result.settling_time[0], result.metrics["interpolated_settling_time"][0]
    assert abs(smooth - staircase) < 0.1 + 1e-9


def test_it_moves_continuously_where_the_staircase_jumps():
    """Along x4 near the fmincon design (200 designs 0.01 % apart) the staircase jumps by
    whole 0.1 s steps; the interpolated value moves in steps far smaller than that."""
    scenario = formation.load_scenario("paper", overrides=[*SMOOTH, "time.horizon=80"])
    designs = np.tile(FMINCON, (200, 1))
    designs[:, 3] *= 1.0 + np.linspace(-0.01, 0.01, 200)
    outcome = run(scenario.model, scenario.candidate_params(designs))
    staircase = outcome.metrics["settling_time"]
    smooth = outcome.metrics["interpolated_settling_time"]
    assert np.all(np.isfinite(smooth))
    jumps = np.abs(np.diff(staircase))
    assert jumps.max() >= 0.1 - 1e-9                      # the staircase does step
    assert np.abs(np.diff(smooth)).max() < 0.25 * jumps.max()


def test_the_compiled_loop_gives_numpys_interpolated_settling_time():
    scenario = formation.load_scenario("paper", overrides=SMOOTH)
    batch = scenario.design.as_batch([FMINCON, GA])
    numpy_run = run(scenario.model, scenario.candidate_params(batch))
    compiled = formation.simulate(scenario, batch, backend="compiled")
    np.testing.assert_array_equal(compiled.metrics["interpolated_settling_time"],
                                  numpy_run.metrics["interpolated_settling_time"])


def test_gradient_methods_minimise_it_by_default_and_report_the_papers_figure():
    """Issue 30: from the paper's initial point the interior point (300 evaluations) reaches
    the paper's 34.0 s or better on the smooth objective; the summary says what it minimised
    and reports the scenario's own settling time of the design it found."""
    report = formation.optimize(formation.load_scenario("paper"), "interior-point", 300)
    summary = report.summary
    assert summary["objective"] == "interpolated_settling_time"
    assert summary["reported"]["minimised"] == "interpolated_settling_time"
    found = formation.simulate(formation.load_scenario("paper"), summary["best_design"])
    assert summary["reported"]["settling_time"] == found.settling_time[0] <= 34.0


def test_smooth_off_and_other_methods_keep_the_scenarios_metric():
    off = formation.optimize(formation.load_scenario("paper", overrides=["objective.smooth=off"]),
                             "interior-point", 30)
    ga = formation.optimize(formation.load_scenario("paper"), "ga", 40, options={"pop_size": 20})
    for report in (off, ga):
        assert report.summary["objective"] == "settling_time" and "reported" not in report.summary
