"""The runtime commands through typer's CliRunner, bad input included."""

import csv
import json

from typer.testing import CliRunner

from harvest.cli import app

runner = CliRunner()


def _error_lines(result):
    return [line for line in result.output.splitlines() if line.startswith("error:")]


def test_reproduce_compensation_writes_json(tmp_path):
    out = tmp_path / "t2.json"
    result = runner.invoke(app, ["reproduce", "compensation", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "Table 2" in result.output and "20/20" in result.output
    data = json.loads(out.read_text())
    first = next(iter(data.values()))
    assert first["all_points_match"] and first["all_stats_match"]


def test_reproduce_compensation_per_axis_markdown(tmp_path):
    out = tmp_path / "t2.md"
    result = runner.invoke(app, ["reproduce", "compensation", "--trigger", "per_axis", "--tolerance", "10",
                                 "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert out.read_text().startswith("### Table 2")


def test_user_trials_file(tmp_path):
    trials = tmp_path / "mine.csv"
    trials.write_text("trial,xs,ys,zs,xe,ye,ze,xc,yc,zc\n1,709,221,706,686,225,647,732,219,706\n"
                      "2,100,100,700,95,95,650,,,\n")
    result = runner.invoke(app, ["reproduce", "compensation", "--trials", str(trials)])
    assert result.exit_code == 0, result.output
    assert "expected x_ce" in result.output


def test_malformed_trials_cell_is_one_error_line(tmp_path):
    trials = tmp_path / "bad.csv"
    trials.write_text("trial,xs,ys,zs,xe,ye,ze\n1,709,221,706,686,225,647\n2,464,23x2,710,450,249,652\n")
    result = runner.invoke(app, ["reproduce", "compensation", "--trials", str(trials)])
    assert result.exit_code == 2
    assert _error_lines(result) == [f"error: {trials}:3: column 'ys': '23x2' is not a number; "
                                    "write millimetres such as 709 or 223.5"]
    assert "Traceback" not in result.output


def test_missing_trials_file_and_bad_trigger(tmp_path):
    result = runner.invoke(app, ["reproduce", "compensation", "--trials", str(tmp_path / "nope.csv")])
    assert result.exit_code == 2 and len(_error_lines(result)) == 1
    result = runner.invoke(app, ["reproduce", "compensation", "--trigger", "both"])
    assert result.exit_code == 2 and "per_axis" in _error_lines(result)[0]


def test_unknown_set_key_is_one_error_line():
    result = runner.invoke(app, ["simulate", "--cycles", "2", "--set", "compensation.tolerence_mm=5"])
    assert result.exit_code == 2
    lines = _error_lines(result)
    assert len(lines) == 1 and "unknown config key 'compensation.tolerence_mm'" in lines[0]
    assert "compensation.tolerance_mm" in lines[0]  # the valid keys are listed


def test_simulate_writes_cycles_csv(tmp_path):
    out = tmp_path / "cycles.csv"
    result = runner.invoke(app, ["simulate", "--cycles", "25", "--seed", "1", "--set", "compensation.tolerance_mm=12",
                                 "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "Simulated harvesting cycles" in result.output
    rows = list(csv.DictReader(out.open()))
    assert len(rows) == 25
    assert {"cycle", "scenario", "outcome", "compensated", "regrasps", "total_s", "inflate_approach_s",
            "compensation_s", "swallow_s", "deflate_s", "snap_off_s", "descend_s", "place_s", "home_s"} <= set(rows[0])


def test_simulate_out_must_be_csv(tmp_path):
    result = runner.invoke(app, ["simulate", "--cycles", "2", "--out", str(tmp_path / "c.json")])
    assert result.exit_code == 2 and len(_error_lines(result)) == 1


def test_cycle_time_and_success_rate(tmp_path):
    out = tmp_path / "ct.csv"
    result = runner.invoke(app, ["reproduce", "cycle-time", "--cycles", "150", "--seed", "2", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert "measured on the robot" in result.output and "×" in result.output
    assert out.read_text().startswith("path,source,n,")
    result = runner.invoke(app, ["reproduce", "success-rate", "--trials", "40"])
    assert result.exit_code == 0, result.output
    assert "27/30" in result.output and "32/36" in result.output


def test_bad_config_value_is_one_error_line():
    result = runner.invoke(app, ["reproduce", "success-rate", "--trials", "5",
                                 "--set", "confusion.slip.normal=[0.5, 0.5, 0.5]"])
    assert result.exit_code == 2 and "sum to 1" in _error_lines(result)[0]
    result = runner.invoke(app, ["reproduce", "cycle-time", "--cycles", "0"])
    assert result.exit_code == 2 and "--cycles" in _error_lines(result)[0]
