"""The simulator: reproducible, consistent records, plug-in frames, tables."""

import csv
import io

import numpy as np
import pytest

from harvest.engine.config import load_config
from harvest.runtime.controller import STAGES
from harvest.runtime.reproduce_cycles import (cycle_time_table, cycles_csv, run_simulation, simulate_summary,
                                              success_rate_table)
from harvest.runtime.settings import SCENARIOS, controller_settings, sim_settings
from harvest.runtime.simulator import draw, simulate


def _settings(*overrides):
    cfg = load_config("harvestflex", overrides)
    return sim_settings(cfg), controller_settings(cfg)


def test_same_seed_same_cycles():
    a = [r.total_s for r in run_simulation(40, seed=3)]
    b = [r.total_s for r in run_simulation(40, seed=3)]
    assert a == b and a != [r.total_s for r in run_simulation(40, seed=4)]


def test_truncated_normal_is_never_negative():
    rng = np.random.default_rng(0)
    assert min(draw(rng, (0.1, 1.0)) for _ in range(500)) >= 0
    assert draw(rng, (0.5, 0.0)) == 0.5


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_scenario_ends_at_home_with_consistent_stages(name):
    sim, ctl = _settings()
    for record in simulate(sim, ctl, 15, seed=1, scenarios=[name] * 15):
        assert record.ended_at_home and record.path[-1] == "home"
        assert record.total_s == pytest.approx(sum(record.stages[s] for s in STAGES))
        if record.aborted:
            assert "place" not in record.path


def test_perfect_classifiers_handle_every_scenario():
    eye = "[1.0, 0.0, 0.0]", "[0.0, 1.0, 0.0]", "[0.0, 0.0, 1.0]"
    sim, ctl = _settings(*[f"confusion.grasp.{r}={v}" for r, v in zip(("ripe", "empty", "unripe"), eye)],
                         *[f"confusion.slip.{r}={v}" for r, v in zip(("normal", "slipping", "slipped"), eye)],
                         "sim.slip_onset_frames=[0, 8]")
    expected = {"normal": "harvested", "misaligned": "harvested", "empty_grasp": "aborted_empty",
                "misgrasp": "aborted_misgrasp", "slipped": "aborted_slipped", "slipping": "harvested"}
    for name, outcome in expected.items():
        records = simulate(sim, ctl, 10, seed=2, scenarios=[name] * 10)
        assert {r.outcome for r in records} == {outcome}, name
        if name == "slipping":
            assert all(r.regrasps == 1 for r in records)
        if name == "misaligned":
            assert all(r.compensated for r in records)


def test_signal_never_seen_means_misaligned_gripper_misses():
    sim, ctl = _settings("signal.never_seen_rate=1.0", "confusion.grasp.empty=[0.0, 1.0, 0.0]")
    records = simulate(sim, ctl, 10, seed=0, scenarios=["misaligned"] * 10)
    assert all(not r.compensated and r.outcome == "aborted_empty" for r in records)
    assert all(0.95 <= r.stages["compensation"] <= 1.0 for r in records)


def test_plugged_in_frame_functions_are_used():
    sim, ctl = _settings()
    calls = []

    def grasp_frame(scenario, frame_index, rng):
        calls.append((scenario.name, frame_index))
        return [0.05, 0.9, 0.05]  # a "model" that always sees an empty gripper

    records = simulate(sim, ctl, 5, seed=0, scenarios=["normal"] * 5, grasp_frame=grasp_frame)
    assert {r.outcome for r in records} == {"aborted_empty"}
    assert calls[:2] == [("normal", 0), ("normal", 1)]


def test_cycles_csv_columns_sum_to_total():
    text = cycles_csv(run_simulation(60, seed=5))
    rows = list(csv.DictReader(io.StringIO(text)))
    assert len(rows) == 60
    for row in rows:
        assert sum(float(row[f"{s}_s"]) for s in STAGES) == pytest.approx(float(row["total_s"]), abs=1e-9)
        if row["outcome"].startswith("aborted"):
            assert float(row["place_s"]) == 0.0


def test_tables_have_paper_beside_simulated():
    records = run_simulation(300, seed=0)
    summary = simulate_summary(records, 0)
    assert summary.data["all"]["cycles"] == 300
    ct = cycle_time_table(records, 0)
    assert ct.data["original"]["paper"]["total"] == [10.81, 0.39]
    assert ct.data["empty_grasp"]["paper"]["snap_off"] is None and ct.data["empty_grasp"]["n"] > 0
    assert abs(ct.data["original"]["measured"]["total"][0] - 10.81) < 0.6
    assert "measured on the robot" in " ".join(ct.notes)


def test_success_rate_follows_the_per_frame_accuracy():
    """Behaviour, not calibration: the empty-grasp abort rate rises with the monitor's per-frame
    accuracy on empty grippers, from 0 (never says empty) to 1 (always does)."""
    rates = []
    for p_empty in (0.0, 0.3, 0.6, 1.0):
        row = f"confusion.grasp.empty=[{1 - p_empty:.2f}, {p_empty:.2f}, 0.0]"
        rates.append(success_rate_table(120, seed=0, overrides=[row]).data["empty_grasp"]["measured"]["rate"])
    assert rates[0] == 0.0 and rates[-1] == 1.0
    assert rates == sorted(rates) and rates[1] < rates[2], rates


def test_success_rate_without_models_says_it_is_calibrated():
    table = success_rate_table(20, seed=0)
    assert "not a result" in table.title
    assert {entry["kind"] for entry in table.data.values()} == {"calibrated to the paper's counts — not a result"}
    assert "not a result" in table.to_markdown()


def test_row_kind_names_what_decided_each_scenario():
    from pathlib import Path

    from harvest.runtime.models import ModelWeights
    from harvest.runtime.reproduce_cycles import CALIBRATED, row_kind

    grasp_only = ModelWeights(grasp=Path("g.pt"))
    assert row_kind("empty_grasp", grasp_only).startswith("computed")
    assert row_kind("normal", grasp_only) == "partly computed: grasp model, slip calibrated rows"
    chain = ModelWeights(grasp=Path("g.pt"), slip=Path("s.pt"), snap=Path("n.pt"))
    assert "rendered frames" in row_kind("slipped", chain)
    assert row_kind("slipped", None) == CALIBRATED
