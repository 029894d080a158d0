"""Classification metrics equal sklearn's classification_report and confusion_matrix."""

import numpy as np
import pytest
from sklearn.metrics import classification_report
from sklearn.metrics import confusion_matrix as sk_confusion

from harvest.engine.metrics import classification_metrics


@pytest.mark.parametrize("seed", range(6))
def test_matches_sklearn(seed):
    rng = np.random.default_rng(seed)
    n, k = int(rng.integers(1, 60)), 3
    y_true = rng.integers(0, k, n)
    # mostly right, with some errors; seed 0 also has a class never predicted
    y_pred = np.where(rng.random(n) < 0.7, y_true, rng.integers(0, k, n))
    if seed == 0:
        y_pred[y_pred == 2] = 1
    ours = classification_metrics(y_true, y_pred, k)
    ref = classification_report(y_true, y_pred, labels=list(range(k)), output_dict=True, zero_division=0)
    for c in range(k):
        assert ours["per_class"][str(c)]["P"] == pytest.approx(ref[str(c)]["precision"], abs=1e-12)
        assert ours["per_class"][str(c)]["R"] == pytest.approx(ref[str(c)]["recall"], abs=1e-12)
        assert ours["per_class"][str(c)]["F1"] == pytest.approx(ref[str(c)]["f1-score"], abs=1e-12)
        assert ours["per_class"][str(c)]["support"] == ref[str(c)]["support"]
    assert ours["macro"]["F1"] == pytest.approx(ref["macro avg"]["f1-score"], abs=1e-12)
    assert ours["weighted"]["F1"] == pytest.approx(ref["weighted avg"]["f1-score"], abs=1e-12)
    assert ours["accuracy"] == pytest.approx(float(np.mean(y_true == y_pred)), abs=1e-12)
    assert ours["confusion"] == sk_confusion(y_true, y_pred, labels=list(range(k))).tolist()


def test_hand_computed_case():
    m = classification_metrics([0, 0, 1, 1, 2, 2], [0, 1, 1, 1, 2, 0], 3)
    assert m["confusion"] == [[1, 1, 0], [0, 2, 0], [1, 0, 1]]  # rows true, columns predicted
    assert m["per_class"]["1"]["P"] == pytest.approx(2 / 3)
    assert m["per_class"]["2"]["R"] == pytest.approx(0.5)
    assert m["accuracy"] == pytest.approx(4 / 6)


def test_out_of_range_label():
    with pytest.raises(ValueError, match="0..2"):
        classification_metrics([0, 3], [0, 1], 3)
