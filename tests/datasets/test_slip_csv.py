"""SlipData CSV: parsing errors with exact file:line messages, windows, labels, split, oversampling."""

from pathlib import Path

import numpy as np
import pytest

from harvest.datasets.slip import (COLUMNS, SlipSequence, check_slip, future_label, make_windows, oversample,
                                   read_slip_csv, resolve_slip_csv, split_windows)
from harvest.errors import HarvestError

HEADER = ",".join(COLUMNS)


def write_csv(tmp_path: Path, rows: list[str], header: str = HEADER) -> Path:
    path = tmp_path / "slip.csv"
    path.write_text("\n".join([header, *rows]) + "\n", encoding="utf-8")
    return path


def row(seq="a", frame=0, label=0, w="0.3"):
    return f"{seq},{frame},0.4,0.3,0.3,{w},0.4,0.5,0.5,{label}"


def sequence(name: str, labels: list[int], offset: float = 0.0) -> SlipSequence:
    t = len(labels)
    feats = np.tile(np.arange(t, dtype=np.float32)[:, None] + offset, (1, 7))
    return SlipSequence(name, np.arange(t), feats, np.asarray(labels, np.int64))


# ---------------------------------------------------------------- reading and errors


def test_reads_sequences_in_order(tmp_path):
    path = write_csv(tmp_path, [row("a", 0), row("a", 1, 1), row("b", 0, 2), row("a", 2, 2)])
    seqs = read_slip_csv(path)
    assert [s.name for s in seqs] == ["a", "b"]
    assert seqs[0].frames.tolist() == [0, 1, 2]
    assert seqs[0].labels.tolist() == [0, 1, 2]
    assert seqs[0].features.shape == (3, 7)
    assert seqs[0].features.dtype == np.float32
    np.testing.assert_allclose(seqs[0].features[0], [0.4, 0.3, 0.3, 0.3, 0.4, 0.5, 0.5])
    assert check_slip(path) == []


def test_extra_columns_are_ignored(tmp_path):
    path = write_csv(tmp_path, [row() + ",frame_0001.jpg"], header=HEADER + ",image")
    assert len(read_slip_csv(path)[0]) == 1


@pytest.mark.parametrize("rows, header, expected", [
    ([row()], "sequence,frame,strawberry_area,gripper_area,background_area,w,h,x,y",
     "{p}:1: missing column(s) 'label'; the header must name " + HEADER),
    ([row(), row("a", 1, w="abc")], HEADER,
     "{p}:3: column 'w' value 'abc' is not a number; write a decimal number such as 0.25"),
    ([row(w="nan")], HEADER,
     "{p}:2: column 'w' is nan; features must be finite numbers (write 0 when the strawberry is not seen)"),
    ([row(w="inf")], HEADER,
     "{p}:2: column 'w' is inf; features must be finite numbers (write 0 when the strawberry is not seen)"),
    ([row(label=3)], HEADER,
     "{p}:2: label '3' is not one of 0 (normal), 1 (slipping), 2 (slipped); fix the label"),
    ([row(label=-1)], HEADER,
     "{p}:2: label '-1' is not one of 0 (normal), 1 (slipping), 2 (slipped); fix the label"),
    ([row("a", 0), row("a", 2), row("a", 1)], HEADER,
     "{p}:4: frame 1 of sequence 'a' comes after frame 2 (line 3); sort the rows by sequence and frame"),
    ([row("a", 0), row("a", 1), row("a", 1)], HEADER,
     "{p}:4: frame 1 of sequence 'a' appears again (first on line 3); remove the duplicate row"),
    ([row("a", "x")], HEADER,
     "{p}:2: frame 'x' is not an integer; number the frames 0, 1, 2, ..."),
    (["a,0,0.4"], HEADER,
     "{p}:2: row has 3 cells but the header has 10; every row needs one value per column"),
    ([], HEADER, "{p}:1: the file has a header but no rows; add one row per frame"),
])
def test_errors_name_file_and_line(tmp_path, rows, header, expected):
    path = write_csv(tmp_path, rows, header)
    with pytest.raises(HarvestError) as info:
        read_slip_csv(path)
    assert str(info.value) == expected.format(p=path)
    blocking = [p for p in check_slip(path) if p.skips_image]
    assert str(blocking[0]) == expected.format(p=path)


def test_a_folder_resolves_to_its_slip_csv(tmp_path):
    path = write_csv(tmp_path, [row()])
    assert resolve_slip_csv(tmp_path) == path
    (tmp_path / "other.csv").write_text(HEADER + "\n")
    assert resolve_slip_csv(tmp_path) == path  # slip.csv wins over other CSVs
    path.unlink()
    (tmp_path / "more.csv").write_text(HEADER + "\n")
    with pytest.raises(HarvestError, match="folder holds 2 CSV files and no slip.csv"):
        resolve_slip_csv(tmp_path)
    with pytest.raises(HarvestError, match="SlipData CSV not found"):
        resolve_slip_csv(tmp_path / "nope.csv")


def test_missing_and_empty_files(tmp_path):
    with pytest.raises(HarvestError, match="file not found; check the path"):
        read_slip_csv(tmp_path / "nope.csv")
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(HarvestError, match="the file is empty"):
        read_slip_csv(empty)


def test_check_collects_every_problem_and_gaps_are_warnings(tmp_path):
    path = write_csv(tmp_path, [row("a", 0), row("a", 3), row("a", 4, label=7), row("b", 0, w="x")])
    kinds = [(p.kind, p.line, p.skips_image) for p in check_slip(path)]
    assert kinds == [("frame_gap", 3, False), ("bad_label", 4, True), ("non_numeric", 5, True)]
    gap_only = write_csv(tmp_path, [row("a", 0), row("a", 3)])
    with pytest.warns(UserWarning, match="jumps from frame 0"):
        seqs = read_slip_csv(gap_only)
    assert seqs[0].frames.tolist() == [0, 3]


# ---------------------------------------------------------------- windows and labels


def test_label_rules_on_hand_made_futures():
    future = np.array([0, 1, 1])
    assert future_label(future, "max") == 1
    assert future_label(np.array([0, 2, 1]), "max") == 2
    assert future_label(np.array([2, 1, 0]), "last") == 0
    assert future_label(np.array([0, 1, 1]), "majority") == 1
    assert future_label(np.array([0, 0, 2]), "majority") == 0
    assert future_label(np.array([0, 1, 2]), "majority") == 2  # three-way tie → most severe
    with pytest.raises(HarvestError, match="unknown label rule 'mean'"):
        future_label(future, "mean")


@pytest.mark.parametrize("rule, expected", [
    ("max", [1, 1, 2, 2]),
    ("last", [1, 1, 2, 0]),
    ("majority", [0, 1, 1, 2]),  # last future [1, 2, 0] is a three-way tie → most severe
])
def test_windows_of_a_hand_made_sequence(rule, expected):
    labels = [0, 0, 0, 0, 0, 0, 0, 1, 1, 2, 0]  # 11 frames → 11 - 5 - 3 + 1 = 4 windows
    w = make_windows([sequence("a", labels)], window=5, horizon=3, rule=rule)
    assert len(w) == 4
    assert w.labels.tolist() == expected
    assert w.end.tolist() == [4, 5, 6, 7]
    # window k holds frames k..k+4 (features are the frame index)
    assert w.features[2, :, 0].tolist() == [2, 3, 4, 5, 6]


def test_windows_never_cross_sequences():
    a = sequence("a", [0] * 9, offset=0)
    b = sequence("b", [2] * 10, offset=100)
    short = sequence("c", [1] * 7, offset=1000)  # < 8 frames: no window
    w = make_windows([a, b, short])
    assert len(w) == 2 + 3
    for k in range(len(w)):
        first = w.features[k, 0, 0]
        assert np.all(np.diff(w.features[k, :, 0]) == 1), "a window jumped between sequences"
        assert (first >= 100) == (w.sequence[k] == 1)
    assert w.labels.tolist() == [0, 0, 2, 2, 2]


# ---------------------------------------------------------------- split and oversampling


def many_sequences(n=20, seed=0):
    rng = np.random.default_rng(seed)
    seqs = []
    for i in range(n):
        onset = int(rng.integers(8, 14))
        labels = [0] * onset + [1] * 2 + [2] * (20 - onset - 2) if i % 3 else [0] * 20
        seqs.append(sequence(f"s{i}", labels, offset=1000 * i))
    return seqs


def test_sequence_split_oversamples_training_only():
    seqs = many_sequences()
    split = split_windows(seqs, seed=3)
    assert set(split.train_sequences).isdisjoint(split.val_sequences)
    assert len(split.val_sequences) == 6  # 30 % of 20, stratified: round(0.3*7) + round(0.3*13)
    # every validation window comes from a validation sequence, once
    val_names = {seqs[i].name for i in split.val.sequence}
    assert val_names <= set(split.val_sequences)
    assert len(split.val) == split.counts["val"][0] + split.counts["val"][1] + split.counts["val"][2]
    expected_val = make_windows([s for s in seqs if s.name in split.val_sequences])
    assert sorted(split.val.features[:, 0, 0].tolist()) == sorted(expected_val.features[:, 0, 0].tolist())
    # training windows are balanced after oversampling and are copies of training windows only
    after = split.counts["train_after"]
    assert after[0] == after[1] == after[2] == max(split.counts["train_before"].values())
    assert {seqs[i].name for i in split.train.sequence} <= set(split.train_sequences)
    assert split.counts["all"][0] == split.counts["train_before"][0] + split.counts["val"][0]


def test_standardisation_fitted_on_training_windows():
    seqs = many_sequences()
    split = split_windows(seqs, seed=1)
    unique_train = make_windows([s for s in seqs if s.name in split.train_sequences])
    frames = unique_train.features.reshape(-1, 7)
    np.testing.assert_allclose(split.mean, frames.mean(0), rtol=1e-5)
    np.testing.assert_allclose(split.std, frames.std(0), rtol=1e-4)


def test_split_is_seeded():
    seqs = many_sequences()
    assert split_windows(seqs, seed=5).val_sequences == split_windows(seqs, seed=5).val_sequences
    assert any(split_windows(seqs, seed=5).val_sequences != split_windows(seqs, seed=k).val_sequences
               for k in range(6, 10))


def test_paper_protocol_warns_and_leaks():
    seqs = many_sequences()
    with pytest.warns(UserWarning, match="validation scores are inflated"):
        split = split_windows(seqs, seed=0, paper_protocol=True)
    # oversampled first, then split 7:3 per class: both sides balanced, duplicates on both sides
    val = split.counts["val"]
    assert val[0] == val[1] == val[2]
    train_rows = {w.tobytes() for w in split.train.features}
    assert any(w.tobytes() in train_rows for w in split.val.features)
    assert "identical copy in training" in split.notes[0]


def test_oversample_balances_with_copies():
    w = make_windows([sequence("a", [0] * 8 + [1] * 3 + [2] * 9)])
    out, source = oversample(w, np.random.default_rng(0))
    counts = out.counts()
    assert counts[0] == counts[1] == counts[2]
    np.testing.assert_array_equal(out.features, w.features[source])
    assert source[:len(w)].tolist() == list(range(len(w)))


def test_oversample_to_a_fraction_of_the_majority():
    w = make_windows([sequence("a", [0] * 8 + [1] * 3 + [2] * 29)])  # windows: 1 normal, 3 slipping, 29 slipped
    before = w.counts()
    out, _ = oversample(w, np.random.default_rng(0), target_fraction=0.5)
    assert out.counts() == {0: 14, 1: 14, 2: before[2]}  # round(0.5 * 29)
    with pytest.raises(HarvestError, match="oversample_target must be in"):
        oversample(w, np.random.default_rng(0), target_fraction=0.0)


def test_split_needs_two_sequences():
    with pytest.raises(HarvestError, match="need at least 2 sequences"):
        split_windows([sequence("a", [0] * 20)])
