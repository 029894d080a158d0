"""The snap-off episode simulator: one source of truth for SnapData images and SlipData features.

An episode is a sequence of micro-camera frames during snap-off with a per-frame state:
0 normal (the fruit sits in the gripper; it jitters and sometimes wobbles and settles back),
1 slipping (it slides out over a few frames: the apparent area shrinks and the centre moves,
slowly at first), 2 slipped (it is gone or only a sliver is left and the scene outside fills the
opening; the relieved walls still spring back and breathe, so the view is never frozen).

A soft gripper does not let go at once: for 2-5 frames before the visible slide the fruit creeps
— it sinks a little in the direction it will leave, its visible area shrinks and its centre drifts,
monotonically — and annotators still call these frames normal (they label the visible slide).
The creep moves the fruit about as far as a large normal wobble; what tells it apart is that it
keeps going one way and speeds up (a wobble comes back). Its speed just before the slide is tied
to the slide's first step (a looser grip creeps faster and slides out in fewer frames), so it
also hints at how long the slide will last. This precursor is what makes the next 3 frames
predictable from the last 5 at all; its uncertain length keeps the prediction imperfect.

``snap`` paints the frames, ``slip`` reads the seven features straight from the same frames'
ground-truth masks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harvest.datasets.synth.micro import MicroFrame, MicroScene, micro_masks, render_micro_frame, sample_scene

NORMAL, SLIPPING, SLIPPED = 0, 1, 2
STATE_NAMES = ("normal", "slipping", "slipped")
# Episode mix tuned so that 5-frame windows labelled by the worst of the next 3 frames land near
# the paper's 719 normal / 157 slipping / 1962 slipped (25 % / 6 % / 69 %).
EPISODE_KINDS = ("normal", "slip", "slipped")
EPISODE_WEIGHTS = (0.22, 0.30, 0.48)
FEATURE_SIZE = (160, 120)  # SlipData's fast path renders masks at this size (features are shares)
FEATURES = ("strawberry_area", "gripper_area", "background_area", "w", "h", "x", "y")
PRECURSOR_FRAMES = (2, 5)  # frames of creep before the labelled slide, inclusive range
# Creep speed on the last frame before the slide, as a fraction of the slide's first step; and
# how the fruit's apparent radius shrinks per unit of creep (relative to the opening): it creeps
# along the gripper axis, away from the lens, so it mostly looks smaller and drifts a little.
# Tuned so that the centre moves about 0.1-0.35 of the opening over the 4 frames before the slide
# (a normal wobble moves up to ~0.22): the LSTM reaches macro-F1 ~0.85, not 1.0, because the
# creep's length (2-5 frames) and the slide's length (2-4 frames) stay uncertain.
CREEP_SPEED = (0.45, 0.75)
CREEP_TAU = (2.0, 3.125)  # frames: e-folding of the creep's acceleration
CREEP_SHRINK = 1.2


@dataclass
class Episode:
    """One snap-off sequence: the fixed scene, its frames and their ground-truth states (T,) int.

    ``precursor`` is the first frame of the creep before the slide (== the slide onset when there
    is none); the frames in between are labelled normal.
    """

    scene: MicroScene
    frames: list[MicroFrame]
    states: np.ndarray
    kind: str
    precursor: int = -1


def _timeline(rng: np.random.Generator, kind: str, n: int, grip: float) -> tuple[int, int]:
    """(onset, slide): first slipping frame and number of slipping frames (n, 0 = never slips).

    ``grip`` in [0, 1] is how loosely the fruit is held: a loose grip slides out in 2 frames, a
    firm one that still fails takes up to 4.
    """
    if kind == "normal":
        return n, 0
    if kind == "slip":
        slide = int(np.clip(np.rint(4.0 - 2.0 * grip + rng.normal(0, 0.3)), 2, 4))
        return int(rng.integers(4, max(5, n - slide - 2))), slide
    slide = int(rng.integers(0, 3))
    return (int(rng.integers(0, 3)) if slide else 0), slide


def _creep(f: int, start: int, onset: int, speed: float, tau: float) -> float:
    """Creep distance (image-height units) at frame ``f``: 0 before ``start``, held from the onset
    on. It accelerates towards the slide like frictional creep before breakaway: the step of
    frame ``j`` is ``speed * exp((j - onset + 1) / tau)``, so the last frame before the slide
    moves ``speed`` and each earlier one a factor exp(1/tau) less."""
    last = min(f, onset - 1)
    if last < start:
        return 0.0
    return float(speed * np.exp((np.arange(start, last + 1) - onset + 1) / tau).sum())


def simulate_episode(rng: np.random.Generator, kind: str | None = None, length: int | None = None) -> Episode:
    """Simulate one snap-off episode.

    Args:
        rng: the episode's random stream.
        kind: "normal" | "slip" (normal with a creep at its end, then slipping, then slipped) |
            "slipped" (the fruit slips at once or is already gone), or None to draw one by
            EPISODE_WEIGHTS.
        length: number of frames (default: 15..26, about 0.5-0.9 s of video).
    """
    if kind is None:
        kind = EPISODE_KINDS[int(rng.choice(len(EPISODE_KINDS), p=EPISODE_WEIGHTS))]
    if kind not in EPISODE_KINDS:
        raise ValueError(f"episode kind must be one of {EPISODE_KINDS}, got {kind!r}")
    n = int(length if length is not None else rng.integers(15, 27))
    scene = sample_scene(rng, ripeness=float(rng.uniform(0.7, 1.1)))  # it passed the grasp check
    opening0 = float(rng.uniform(0.2, 0.34))
    radius0 = opening0 * float(rng.uniform(0.95, 1.4))
    direction = rng.uniform(0, 2 * np.pi)
    offset0 = opening0 * float(rng.uniform(0.0, 0.2))
    base = np.array([np.cos(direction), np.sin(direction)]) * offset0
    grip = float(rng.uniform())
    onset, slide = _timeline(rng, kind, n, grip)
    lead = int(rng.integers(PRECURSOR_FRAMES[0], PRECURSOR_FRAMES[1] + 1))
    start = max(onset - lead, 0) if onset < n else n  # an episode that never slips never creeps
    slip_dir = rng.uniform(0, 2 * np.pi)
    heading = np.array([np.cos(slip_dir), np.sin(slip_dir)])
    travel = opening0 * float(rng.uniform(0.9, 1.3)) + 0.5 * radius0
    shrink = float(rng.uniform(0.3, 0.5))
    # creep speed just before the slide: a fraction of the slide's first step (the fruit does
    # not jump from still to fast: a quick slide is heralded by a quicker creep)
    creep_speed = float(rng.uniform(*CREEP_SPEED)) * travel * (1.0 / (slide + 1)) ** 1.7
    creep_tau = float(rng.uniform(*CREEP_TAU))
    sliver = rng.random() < 0.4  # a part of the fruit stays caught at the rim
    wobble_at = int(rng.integers(0, n)) if rng.random() < 0.45 else -1
    wobble_len = int(rng.integers(3, 6))
    wobble_amp = opening0 * float(rng.uniform(0.05, 0.22))
    wobble_dir = rng.uniform(0, 2 * np.pi)
    jitter = np.cumsum(rng.normal(0, 0.006, (n, 2)), axis=0)
    scale_jitter = np.exp(np.cumsum(rng.normal(0, 0.01, n)))
    # the soft walls breathe as the arm pulls: the opening is never perfectly still
    opening_jitter = np.exp(np.cumsum(rng.normal(0, 0.012, n)))
    # relieved of the fruit the walls spring back and ring down (a few % of the opening)
    ring_amp, ring_phase = float(rng.uniform(0.02, 0.06)), float(rng.uniform(0, 2 * np.pi))
    frames, states = [], np.zeros(n, np.int64)
    for f in range(n):
        creep = _creep(f, start, onset, creep_speed, creep_tau)
        # the fruit sinks away from the lens as it creeps: a creep of a tenth of the opening
        # costs it 12 % of its apparent radius
        pos = base + jitter[f] + creep * heading
        radius = radius0 * scale_jitter[f] * max(1.0 - CREEP_SHRINK * creep / opening0, 0.5)
        opening = opening0 * opening_jitter[f]
        if 0 <= wobble_at <= f < wobble_at + wobble_len and f < onset:
            bump = np.sin(np.pi * (f - wobble_at + 1) / (wobble_len + 1))
            pos = pos + wobble_amp * bump * np.array([np.cos(wobble_dir), np.sin(wobble_dir)])
            radius *= 1.0 - 0.06 * bump
        if f >= onset:
            if f < onset + slide:
                states[f] = SLIPPING
                progress = ((f - onset + 1) / (slide + 1)) ** 1.7  # slow start: subtle onset
            else:
                states[f] = SLIPPED
                after = f - onset - slide + 1
                progress = 0.85 if sliver else 1.0 + 0.35 * after  # sliver: caught at the rim
                opening *= 1.0 + ring_amp * np.exp(-after / 3.0) * np.cos(2.1 * after + ring_phase)
            pos = pos + travel * progress * heading
            fade = 1.0 if (sliver or progress <= 1.0) else max(0.0, 1.0 - 0.3 * (progress - 1.0) / 0.35)
            radius *= (1.0 - shrink * min(progress, 1.0)) * fade
            opening *= 1.0 - 0.15 * min(progress, 1.0)  # walls relax onto nothing
        frames.append(MicroFrame(opening, float(pos[0]), float(pos[1]), float(max(radius, 0.0))))
    return Episode(scene, frames, states, kind, start if onset < n else n)


def features_from_masks(fruit: np.ndarray, background: np.ndarray) -> np.ndarray:
    """SlipData's 7 features of one frame from its ground-truth masks.

    Args:
        fruit, background: (H, W) bool visible strawberry / scene outside the gripper.

    Returns:
        (7,) float64: strawberry, gripper and background pixel shares (summing to 1; gripper =
        1 - strawberry - background) and the strawberry box w, h, centre x, centre y normalised
        to the image (zeros when no strawberry is visible).
    """
    height, width = fruit.shape
    total = float(height * width)
    straw = float(fruit.sum()) / total
    back = float(background.sum()) / total
    box = np.zeros(4)
    if straw > 0:
        ys = np.flatnonzero(fruit.any(1))
        xs = np.flatnonzero(fruit.any(0))
        x0, x1, y0, y1 = xs[0], xs[-1] + 1, ys[0], ys[-1] + 1
        box = np.array([(x1 - x0) / width, (y1 - y0) / height, (x0 + x1) / 2 / width, (y0 + y1) / 2 / height])
    return np.concatenate([[straw, 1.0 - straw - back, back], box])


def episode_features(episode: Episode, size: tuple[int, int] = FEATURE_SIZE) -> np.ndarray:
    """(T, 7) features of every frame, from masks rendered at ``size`` (no colour: fast)."""
    rows = []
    for frame in episode.frames:
        fruit, background, _, _ = micro_masks(episode.scene, frame, size)
        rows.append(features_from_masks(fruit, background))
    return np.array(rows)


def render_snap_episode(episode: Episode, size: tuple[int, int], rng: np.random.Generator):
    """Paint every frame of an episode.

    Args:
        episode: from :func:`simulate_episode`.
        size: (width, height) in pixels.
        rng: draws per-frame camera noise and blur.

    Yields:
        (image, fruit, background) per frame: (H, W, 3) uint8 RGB and (H, W) bool masks.
    """
    for frame in episode.frames:
        yield render_micro_frame(episode.scene, frame, size, rng)


def window_labels(states: np.ndarray, window: int = 5, horizon: int = 3) -> np.ndarray:
    """Labels of every window of one sequence by the ``max`` rule (SPEC §5): for each start t,
    the worst state among frames t+window .. t+window+horizon-1. Returns (max(T-window-horizon+1, 0),)."""
    n = len(states) - window - horizon + 1
    return np.array([states[t + window:t + window + horizon].max() for t in range(max(n, 0))], np.int64)
