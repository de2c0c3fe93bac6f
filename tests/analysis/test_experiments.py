"""The tables' text: what a person reads of a batch of trials."""


def test_table_text_shows_each_estimates_status_and_a_dash_as_wide_as_its_column():
    from drake_leap.analysis.experiments import fmt, table_text

    row = {"object": "mango", "true_stiffness_n_per_mm": 0.034, "paper_estimate_n_per_mm": 0.035,
           "estimated_stiffness_n_per_mm": 0.05, "error_percent": 47.0, "settle_deformation_mm": None,
           "settle_time_s": None, "status": "not_converged", "stiffness_interval_n_per_mm": [-0.06, 0.16]}
    line = table_text([row]).splitlines()[-1]
    assert line.endswith("not converged, 95 % [-0.0600, 0.1600]")
    assert fmt(None, ">8.3f") == "       —" and fmt(None, ".2f") == "—"
    assert table_text([row | {"status": "converged"}]).splitlines()[-1].endswith("  converged")
