"""Real models in the simulated cycle: synthetic micro-camera frames through trained classifiers.

Torch-free: the models arrive as plain callables (built by ``harvest.export.adapters``, which
is imported only when weights are given). Two frame functions for :func:`simulator.simulate`:

- :class:`RenderedGraspFrames` renders one deflating-stage frame of the cycle's true grasp class
  (``render_grasp_frame``: 0 ripe held, 1 empty, 2 unripe held) and returns the grasp model's
  output for it.
- :class:`RenderedSlipFrames` plays one synthetic snap-off episode per snap-off stage and returns
  the slip model's output frame by frame. The episode sets the cycle's slip timeline: the
  simulated world's onset and length of slipping are taken from the episode, so what the model
  sees and what happens at placing agree. Per frame the 7 features are either read from the
  episode's ground-truth masks or, with a snap SRR-Net, extracted from the rendered image.

For a robot, :func:`camera_perception` wraps a camera and a model into the controller's
zero-argument perception callable.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional, Tuple

import numpy as np

from harvest.errors import HarvestError
from harvest.runtime.monitors import GRASP_EMPTY, SLIP_NORMAL, SLIP_SLIPPED, SLIP_SLIPPING
from harvest.runtime.perception import Reading

SLIPPING_SCENARIOS = ("slipping", "misaligned_slipping")
MAX_REDRAWS = 200  # episodes drawn at most to find one of the wanted shape (expected: a few)


def frame_size_for(imgsz: int) -> Tuple[int, int]:
    """(width, height) of rendered frames for a model of input side ``imgsz``: 4:3, at least ``imgsz`` high.

    Rendering costs far more than a small model (640×480 ≈ 10× 160×120), and the model shrinks
    the frame to ``imgsz`` anyway, so frames are rendered at the smallest of 160×120, 320×240,
    640×480 that still covers the input.
    """
    for width, height in ((160, 120), (320, 240), (640, 480)):
        if height >= imgsz:
            return width, height
    return 640, 480


class RenderedGraspFrames:
    """Simulator grasp frames: a synthetic frame of the true class, classified by a real model.

    Args:
        classify: (H, W, 3) uint8 RGB → class or (3,) probabilities.
        frame_size: (width, height) of the rendered frames.
    """

    def __init__(self, classify: Callable[[np.ndarray], Any], frame_size: Tuple[int, int] = (160, 120)):
        self.classify = classify
        self.frame_size = tuple(frame_size)

    def __call__(self, scenario, frame_index: int, rng: np.random.Generator):
        from harvest.datasets.synth import render_grasp_frame

        return self.classify(render_grasp_frame(scenario.grasp_truth(), rng, self.frame_size))


class RenderedSlipFrames:
    """Simulator slip frames: one synthetic snap-off episode per stage through a real slip path.

    Args:
        push: (7,) raw features → (3,) probabilities, or None while the window fills
            (``SlipPredictor.push``).
        reset: forgets the window (``SlipPredictor.reset``); called at every stage's first frame.
        stage_frames: frames in one snap-off stage (its duration / the frame period); episodes
            are drawn this long so the slip happens inside the stage.
        extract: (H, W, 3) uint8 RGB → (7,) features (a snap SRR-Net), or None to use the
            episode's ground-truth features.
        frame_size: (width, height) of rendered frames (only with ``extract``).
    """

    def __init__(self, push: Callable[[np.ndarray], Any], reset: Callable[[], None], stage_frames: int,
                 extract: Optional[Callable[[np.ndarray], np.ndarray]] = None,
                 frame_size: Tuple[int, int] = (160, 120)):
        self.push = push
        self.reset = reset
        self.stage_frames = max(int(stage_frames), 8)  # the episode model needs room for an onset
        self.extract = extract
        self.frame_size = tuple(frame_size)
        self._episode = None
        self._features: Optional[np.ndarray] = None
        self._frames = None
        self._index = -1

    def _draw(self, scenario, rng: np.random.Generator):
        """An episode whose states are what this snap-off of ``scenario`` should show."""
        from harvest.datasets.synth import simulate_episode

        n = self.stage_frames
        if scenario.grasp_truth() == GRASP_EMPTY:
            return _emptied(_all_slipped(rng, n))  # nothing is held: nothing is seen
        if scenario.secondary:
            lost = scenario.slip_truth(0) == SLIP_SLIPPED
            return _all_slipped(rng, n) if lost else simulate_episode(rng, "normal", n)
        if scenario.name in SLIPPING_SCENARIOS:
            episode = simulate_episode(rng, "slip", n)
            states = episode.states
            scenario.slip_onset = int(np.flatnonzero(states != SLIP_NORMAL)[0])
            scenario.slip_length = int((states == SLIP_SLIPPING).sum())
            return episode
        if scenario.name == "slipped":
            episode = _all_slipped(rng, n)
            scenario.slip_onset = 0
            return episode
        return simulate_episode(rng, "normal", n)

    def _start(self, scenario, rng: np.random.Generator) -> None:
        from harvest.datasets.synth import episode_features, render_snap_episode

        self._episode = self._draw(scenario, rng)
        self._index = -1
        self.reset()
        if self.extract is None:
            self._features = episode_features(self._episode)
        else:
            self._frames = render_snap_episode(self._episode, self.frame_size, rng)

    def _next_features(self, rng: np.random.Generator) -> np.ndarray:
        """Features of the episode's next frame; past its end the last frame's state holds."""
        self._index += 1
        last = len(self._episode.frames) - 1
        if self.extract is None:
            return self._features[min(self._index, last)]
        if self._index <= last:
            image, _, _ = next(self._frames)
        else:
            from harvest.datasets.synth import render_micro_frame

            image, _, _ = render_micro_frame(self._episode.scene, self._episode.frames[last], self.frame_size, rng)
        return self.extract(image)

    def __call__(self, scenario, frame_index: int, rng: np.random.Generator):
        if frame_index <= 0 or self._episode is None or frame_index < self._index:
            self._start(scenario, rng)
        out = None
        while self._index < frame_index:  # frames are consecutive; catch up if one was not read
            out = self.push(self._next_features(rng))
        return out


def _all_slipped(rng: np.random.Generator, n: int):
    """A ``slipped`` episode without slipping frames: the fruit is gone from the first frame."""
    from harvest.datasets.synth import simulate_episode

    for _ in range(MAX_REDRAWS):
        episode = simulate_episode(rng, "slipped", n)
        if not (episode.states == SLIP_SLIPPING).any():
            return episode
    episode.states[:] = SLIP_SLIPPED  # practically unreachable: 1 in 3 draws has no slide
    return episode


def _emptied(episode):
    """The same episode with no fruit in any frame (an empty grasp that passed the grasp check)."""
    frames = [dataclasses.replace(f, fruit_r=0.0) for f in episode.frames]
    return dataclasses.replace(episode, frames=frames)


# ---------------------------------------------------------------------------------------- wiring

@dataclass(frozen=True)
class ModelWeights:
    """Model files for a simulation on real models (any may be None: the config's confusion is used).

    grasp: grasp checkpoint or exported file. slip: slip checkpoint or exported file.
    snap: SnapData SRR-Net (needs ``slip``); without it the slip model reads ground-truth features.
    trust_code: allow TorchScript / .pt2 / .aoti.pt2 files, which run code when loaded (``--trust-code``).
    """

    grasp: Optional[Path] = None
    slip: Optional[Path] = None
    snap: Optional[Path] = None
    trust_code: bool = False

    @property
    def any(self) -> bool:
        return any(p is not None for p in (self.grasp, self.slip, self.snap))

    def describe(self) -> list:
        """Note lines for result tables."""
        lines = []
        if self.grasp is not None:
            lines.append(f"grasp decisions: the grasp model {self.grasp} on synthetic deflating frames")
        if self.slip is not None:
            source = (f"features extracted by the snap SRR-Net {self.snap}" if self.snap is not None
                      else "the episodes' ground-truth features")
            lines.append(f"slip decisions: the slip model {self.slip} on synthetic snap-off episodes ({source}); "
                         "the slip timeline of each cycle is the episode's")
        return lines


def frame_functions(weights: ModelWeights, sim) -> Tuple[Optional[Callable], Optional[Callable]]:
    """``(grasp_frame, slip_frame)`` for :func:`simulator.simulate` from model files; None = config confusion.

    Loads each model once (imports torch through ``harvest.export.adapters``).

    Raises:
        HarvestError: ``snap`` without ``slip``, or an unusable model file.
    """
    if weights.snap is not None and weights.slip is None:
        raise HarvestError("--snap-weights feeds the slip model: add --slip-weights SLIP.pt")
    if not weights.any:
        return None, None
    from harvest.export import adapters

    grasp_frame = slip_frame = None
    if weights.grasp is not None:
        classifier = adapters.load_grasp(weights.grasp, trust_code=weights.trust_code)
        grasp_frame = RenderedGraspFrames(classifier, frame_size_for(classifier.imgsz))
    if weights.slip is not None:
        predictor = adapters.load_slip(weights.slip, trust_code=weights.trust_code)
        extract = adapters.load_snap_features(weights.snap, trust_code=weights.trust_code) if weights.snap is not None else None
        stage = math.floor(sim.timing["snap_off"][0] / sim.slip_frame_period_s + 1e-9)
        size = frame_size_for(extract.imgsz) if extract is not None else (160, 120)
        slip_frame = RenderedSlipFrames(predictor.push, predictor.reset, stage, extract, size)
    return grasp_frame, slip_frame


def camera_perception(camera: Callable[[], Any], model: Callable[[np.ndarray], Any]) -> Callable[[], Any]:
    """A controller perception callable from a camera and a per-frame model (for a robot).

    ``camera()`` returns a frame, ``(frame, capture_time_s)`` or None (no frame); ``model(frame)``
    a class or probabilities (a grasp classifier or a ``SlipPath``). The result carries the
    capture time as a :class:`Reading`, so the controller rejects stale and repeated frames.
    """
    def read():
        got = camera()
        if got is None:
            return None
        frame, stamp = got if isinstance(got, tuple) else (got, None)
        if frame is None:
            return None
        value = model(frame)
        return Reading(value, stamp) if stamp is not None else value

    return read
