"""Golden tests of the relative error compensation against Table 2 (SPEC §3)."""

import math

import pytest

from harvest.reference import paper_tables, table2_rows
from harvest.runtime.compensation import compensate, error_stats, round_half_up
from harvest.runtime.reproduce_compensation import compensation_tables

ROWS = table2_rows()

# Hand-worked per_axis results (the paper's equations): only axes with |d| > 10 mm move.
PER_AXIS = {
    1: (732, 221, 706), 2: (478, 224, 710), 3: (392, 245, 693), 4: (719, 222, 699), 5: (546, 229, 710),
    6: (730, 244, 711), 7: (320, 238, 692), 8: None, 9: (673, 235, 712), 10: (839, 220, 699), 11: None,
    12: (756, 222, 699), 13: (445, 221, 711), 14: (647, 234, 721), 15: (299, 240, 693), 16: (453, 224, 701),
    17: (775, 213, 708), 18: (689, 215, 708), 19: None, 20: (478, 224, 700),
}


def _run(row, trigger):
    return compensate((row["xs"], row["ys"], row["zs"]), (row["xe"], row["ye"], row["ze"]), trigger=trigger)


@pytest.mark.parametrize("row", ROWS, ids=lambda r: f"trial{r['trial']}")
def test_table2_any_trigger_reproduces_every_row(row):
    result = _run(row, "any")
    assert result.error[:2] == (row["dx_visual"], row["dy_visual"])
    expected = None if row["xc"] is None else (row["xc"], row["yc"], row["zc"])
    assert result.point == expected


@pytest.mark.parametrize("row", ROWS, ids=lambda r: f"trial{r['trial']}")
def test_table2_per_axis_trigger(row):
    assert _run(row, "per_axis").point == PER_AXIS[row["trial"]]


def test_row7_moves_both_axes_only_with_any():
    row = ROWS[6]
    assert (row["dx_visual"], row["dy_visual"]) == (4, -12)
    assert _run(row, "any").axes == (True, True)
    assert _run(row, "per_axis").axes == (False, True)


def test_seventeen_rows_compensated():
    assert sum(_run(r, "any").compensated for r in ROWS) == 17


@pytest.mark.parametrize("value,expected", [(223.5, 224), (224.49, 224), (-2.5, -2), (-2.51, -3), (5.0, 5)])
def test_round_half_up(value, expected):
    assert round_half_up(value) == expected


def test_half_millimetre_rounds_up_in_y():
    # trial 2: 232 + 0.5 * (-17) = 223.5 -> 224 (banker's rounding would give 224 too; 220.5 -> 221 tells)
    assert compensate((0, 230, 0), (-20, 249, 0)).point == (20, 221, 0)  # 230 - 9.5 = 220.5


@pytest.mark.parametrize("trigger", ["any", "per_axis"])
def test_error_of_exactly_the_tolerance_does_not_trigger(trigger):
    assert compensate((100, 100, 50), (90, 110, 0), trigger=trigger).point is None  # d = (10, -10)
    assert compensate((100, 100, 50), (89.9, 110, 0), trigger=trigger).point is not None  # |dx| = 10.1


def test_z_is_never_compensated():
    assert compensate((0, 0, 700), (-30, 0, 640)).point == (30, 0, 700)


def test_gains_and_tolerance_are_parameters():
    result = compensate((0, 0, 0), (-4, -4, 0), tolerance_mm=3, kx=0.5, ky=1.0, round_mm=False)
    assert result.point == (2.0, 4.0, 0.0)


def test_bad_inputs_raise_value_error():
    with pytest.raises(ValueError):
        compensate((math.nan, 0, 0), (0, 0, 0))
    with pytest.raises(ValueError):
        compensate((0, 0, 0), (0, 0, 0), trigger="both")


def test_error_stats_match_the_paper_figures():
    paper = paper_tables()["compensation"]
    for key, cols in {"visual_before": ("dx_visual", "dy_visual"), "physical_before": ("dx_physical", "dy_physical"),
                      "physical_after": ("ex_after", "ey_after")}.items():
        for axis, col in enumerate(cols):
            mae, sd, n = error_stats(r[col] for r in ROWS)
            assert f"{mae:.2f}" == f"{paper[key]['MAE'][axis]:.2f}"
            assert f"{sd:.2f}" == f"{paper[key]['SD'][axis]:.2f}"
            assert n == (17 if key == "physical_after" else 20)


def test_error_stats_edge_cases():
    assert math.isnan(error_stats([])[0])
    mae, sd, n = error_stats([None, -3.0])
    assert (mae, n) == (3.0, 1) and math.isnan(sd)
    assert error_stats([1, -1])[:2] == (1.0, pytest.approx(math.sqrt(2)))


def test_reproduction_table_matches_everything_by_default():
    per_trial, stats = compensation_tables()
    assert per_trial.data["all_points_match"] and per_trial.data["all_stats_match"]
    assert per_trial.data["compensated_trials"] == {"measured": 17, "paper": 17}
    assert len(stats.rows) == 6 and all(row[-1] is True for row in stats.rows)  # 12 figures


def test_per_axis_table_reports_the_mismatching_rows():
    per_trial, _ = compensation_tables(trigger="per_axis")
    assert [r["trial"] for r in per_trial.data["trials"] if r["match"]] == [2, 5, 8, 11, 19, 20]
