# Runtime of the HarvestFlex method: error compensation, grasp/slip monitors, the cycle
# controller and the cycle simulator. Override any key with --set a.b=value.
# Units: mm for positions, s for times, fractions for rates; [mean, sd] pairs are normal
# distributions truncated at 0 (the paper reports stage times as mean ± SD).

compensation:                 # SPEC §3, Table 2
  tolerance_mm: 10.0          # mm; the soft gripper absorbs smaller offsets (only |Δ| > 10 triggers)
  kx: 1.0                     # gain on the x error (paper)
  ky: 0.5                     # gain on the y error; y is half-compensated in the paper (swallow direction)
  trigger: any                # any | per_axis; `any` moves both axes when either exceeds the tolerance, as Table 2 does
  signal_timeout_s: 1.0       # s; longest wait for target + gripper after the approach, then go on uncompensated
  poll_period_s: 0.033        # s; how often target/gripper are polled while waiting (one 30 fps camera frame)

controller:                   # limits on perception calls and robot retries
  position_deadline_s: 0.5    # s; a target/gripper call slower than this is ignored (it would overrun the 1 s window)
  frame_deadline_s: 0.2       # s; a grasp/slip classifier call slower than this is "no signal" (two 10 Hz frames)
  stale_after_s: 0.3          # s; a frame captured longer ago than this is stale, i.e. no signal
  home_retries: 2             # extra attempts at `home` when it fails; the cycle must end at home

monitors:                     # SPEC §4-§5
  grasp_consecutive: 2        # frames; the same error class twice in a row aborts (paper)
  slip_consecutive: 2         # frames; the same slip class twice in a row is acted on (paper)
  ripeness_threshold: 0.8     # ripeness score in [0, 1.1]; at or above is ripe (SPEC decision; the paper gives none)

timing:                       # s, [mean, sd]; the paper's stage times of the normal cycle (SPEC §1)
  inflate_approach: [1.25, 0.10]  # inflating & approaching
  swallow: [0.73, 0.00]       # swallowing
  deflate: [0.99, 0.00]       # deflating (grasp check runs here)
  snap_off: [0.63, 0.00]      # snap-off (slip check runs here); also the secondary snap-off's own motion
  descend: [0.98, 0.28]       # descending
  place: [4.36, 0.10]         # placing in the punnet
  home: [1.88, 0.00]          # homing
  re_approach: [0.41, 0.10]   # secondary approach to the compensated point (paper: median 0.41, p95 0.57)

fault_timing:                 # s, [mean, sd]; stage times on the recovery paths (SPEC §1 fault-path table)
  deflate_empty: [0.42, 0.21]     # deflating, aborted on an empty grasp (incl. re-inflating)
  deflate_misgrasp: [0.39, 0.16]  # deflating, aborted on an unripe fruit held
  snap_off_slipped: [0.87, 0.15]  # snap-off, aborted on slipped (incl. releasing)
  snap_off_secondary: [1.26, 0.25]  # snap-off incl. retract, re-inflate and the secondary snap-off

signal:                       # when SRR-Net sees both target and gripper after the approach (simulated)
  latency_median_s: 0.16      # s; paper's compensation signal wait, median (log-normal fit)
  latency_mean_s: 0.23        # s; paper's mean (must exceed the median); p95 of the fit 0.65 s vs paper 0.71 s
  never_seen_rate: 0.0        # fraction of cycles where target or gripper is never detected (tests the 1 s cap)

scenarios:                    # relative weights of the simulated cycle kinds (normalised to sum 1)
  normal: 0.40                # ripe fruit, gripper within tolerance, no slip
  misaligned: 0.15            # gripper off by more than the tolerance (a compensated Table 2 trial)
  misaligned_slipping: 0.05   # both: the paper's "compensation + secondary snap-off" path
  empty_grasp: 0.10           # the fruit is not in the gripper after deflating
  misgrasp: 0.10              # an unripe fruit is held
  slipping: 0.10              # the fruit starts slipping during snap-off (recoverable)
  slipped: 0.10               # the fruit slips out during snap-off

sim:                          # the simulated world
  grasp_frame_period_s: 0.1   # s; grasp classifier rate, 10 Hz (two frames ≈ the paper's 0.33 s abort median)
  slip_frame_period_s: 0.033  # s; slip LSTM rate, 30 fps micro camera (paper's episode acts at frame 12)
  slip_onset_frames: [0, 12]  # frames into the first snap-off where slipping starts (uniform, inclusive)
  slipping_frames: [4, 8]     # frames a slipping fruit stays in the gripper before it has slipped out
  slipped_onset_frames: [0, 3]  # frames into snap-off where a "slipped" fruit is already gone
  aligned_error_mm: 8.0       # mm; |Δx|, |Δy| bound for aligned cycles (uniform), inside the 10 mm tolerance
  miss_if_uncompensated: true  # a misaligned gripper that is not compensated misses the fruit (empty grasp)
  frame_dropout: 0.0          # fraction of classifier frames with no output (tests the no-signal path)

# Per-frame classifier confusion (rows = true class, entries = P(predicted class); each row sums to 1).
# These are NOT the paper's validation scores (grasp P=R=1.00, slip 0.89-0.94): per-frame errors of the
# field trials are unknown, so the rows are set such that the expected field success of the simulated
# monitors lands near the paper's counts (`harvest reproduce success-rate` prints both):
#   empty_grasp 27/30 = 90.0 %, misgrasp 30/33 = 90.9 %, normal 31/32 = 96.9 %,
#   slipping 26/32 = 81.3 %, slipped 32/36 = 88.9 %.
# Simulated with these rows (1000 trials per scenario, seed 0): 89.6, 91.9, 96.4, 81.1, 89.9 %.
# Deciding takes longer than with a perfect classifier, so aborted deflating lasts ~0.5 s (paper 0.42 s).
confusion:                    # per-frame classifier confusion of the simulated monitors (see above)
  grasp:                      # classes 0 ripe held, 1 empty, 2 unripe held
    ripe: [0.990, 0.005, 0.005]     # a ripe fruit rarely looks empty/unripe; normal cycles rarely abort
    empty: [0.410, 0.570, 0.020]    # an empty gripper often looks like a partly seen fruit (labelling rule)
    unripe: [0.380, 0.030, 0.590]   # unripe fruit is confused with ripe under the micro camera's light
  slip:                       # classes 0 normal, 1 slipping, 2 slipped
    normal: [0.950, 0.040, 0.010]   # false slipping alarms cost a secondary snap-off
    slipping: [0.300, 0.620, 0.080] # slipping is short-lived and the rarest class (157 of 2838 windows)
    slipped: [0.150, 0.180, 0.670]  # a gone fruit sometimes still looks like it is sliding (a needless regrasp)
