"""The simulator's compensation signal measured from rendered RGB-D approach frames (harvest.locate.RenderedApproach)."""

import numpy as np

from harvest.engine.config import load_config
from harvest.locate import RenderedApproach
from harvest.runtime.compensation import compensate
from harvest.runtime.settings import controller_settings, sim_settings
from harvest.runtime.simulator import simulate


def settings():
    cfg = load_config("harvestflex")
    return sim_settings(cfg), controller_settings(cfg)


def test_default_signal_is_unchanged_by_the_plug():
    sim, ctl = settings()
    a = simulate(sim, ctl, 6, seed=3)
    b = simulate(sim, ctl, 6, seed=3, approach=None)
    assert [(r.outcome, r.compensated, r.total_s) for r in a] == [(r.outcome, r.compensated, r.total_s) for r in b]


def test_rendered_frames_with_the_perfect_detector_measure_the_designed_offset():
    sim, ctl = settings()
    plug = RenderedApproach(size=(160, 120), noise=False)
    scenarios = ["misaligned", "normal", "misaligned", "normal"]
    records = simulate(sim, ctl, len(scenarios), seed=1, scenarios=scenarios, approach=plug)
    assert len(plug.measured) == len(scenarios) and all(m is not None for _, m in plug.measured)
    for record, (designed, measured) in zip(records, plug.measured):
        # exact planes at 160x120: the measured Δ within 3 mm of the designed one
        assert np.abs(np.subtract(measured, designed)).max() <= 3.0, (designed, measured)
        expected = compensate((designed[0], designed[1], 0.0), (0.0, 0.0, 0.0), ctl.tolerance_mm, ctl.kx, ctl.ky,
                              ctl.trigger).compensated
        margin = abs(max(abs(v) for v in designed) - ctl.tolerance_mm)
        if margin > 3.0:  # clear of the tolerance: the measured decision is the designed one
            assert record.compensated == expected, (record.scenario, designed, measured)
    assert any(r.compensated for r in records) and not all(r.compensated for r in records)


def _shift_hand(detections, pixels):
    """The same detections with the gripper's mask and box moved ``pixels`` to the right."""
    from harvest.runtime.locate import FrameDetections

    masks, boxes = detections.masks.copy(), detections.boxes.copy()
    for i, cls in enumerate(detections.classes):
        if cls == 1:
            masks[i] = np.roll(masks[i], pixels, axis=1)
            boxes[i, [0, 2]] += pixels
    return FrameDetections(boxes, detections.classes, detections.scores, masks, detections.ripeness)


def test_measured_compensation_scores_the_detector_against_the_designed_offset():
    from harvest.locate import measure_compensation, rendered_detections

    size = (160, 120)
    exact = measure_compensation(lambda rgb, inst: rendered_detections(inst, size), cycles=8, seed=1, size=size)
    assert exact["measured_cycles"] == exact["cycles"] == 8 and exact["misaligned_cycles"] == 4
    assert exact["delta_xy_error_mm"]["median"] <= 3.0 and exact["decision_agreement_away_from_tolerance"] == 1.0
    # a gripper seen 6 px off (≈ 20 mm at this size) is a wrong Δ: the score must show it
    shifted = measure_compensation(lambda rgb, inst: _shift_hand(rendered_detections(inst, size), 6), cycles=8,
                                   seed=1, size=size)
    assert shifted["delta_xy_error_mm"]["median"] > 10.0
    assert shifted["decision_agreement"] < 1.0
