# harvest demo: the whole method on synthetic data, from nothing to every reproduced table.
# Two profiles; `harvest demo --profile quick|paper`, any key overridable with
# `--set quick.fault.train=200` (the profile name is the first part of the key).
#
# quick: sized for about 20 minutes on 2 CPU cores (docs/reproduction.md has a measured run), peak memory <= 6 GiB. The models
#   are small-budget versions of the paper's: the tables show the method end to end, not its
#   best figures (train longer with the same commands for those).
# paper: the paper's dataset sizes and 640 px, for a GPU (hours on a CPU).

quick:
  seed: 0                      # one seed for data generation and every training run
  device: cpu                  # cpu | cuda | cuda:N for the three trainings
  fault:                       # FaultData: arm-camera images, classes strawberry + hand
    train: 160                 # images; the paper has 2954 (too slow to train on 2 cores)
    val: 40                    # images; the paper has 779
    size: 320x240              # generated image size WxH (px); 4:3 like the paper's 640x480 cameras
  snap:                        # SnapData: micro-camera snap-off sequences, strawberry + background
    train: 200                 # frames (whole sequences); the paper has 691
    val: 80                    # frames; the paper has 297
    size: 160x120              # px; the micro camera's scene is simple, small frames keep extraction fast
  grasp:                       # GraspData: micro-camera frames in deflating, 3 classes
    train: 300                 # images over 3 classes; the paper has 786
    val: 120                   # images; the paper has 337
    size: 128x96               # px
  slip:                        # SlipData: per-frame features of snap-off sequences
    train: 153                 # sequences (split again by sequence 7:3 when training); the paper's size
    val: 65                    # sequences
  srrnet:                      # SRR-Net on FaultData, then fine-tuned on SnapData (SPEC §5)
    arch: yolo11               # yolo11 (the paper's SRR-Net) | yolo26 (end-to-end, NMS-free: srrnet26_*)
    model: n                   # scale n | s | m
    imgsz: 160                 # px, multiple of 32; the paper uses 640 (CPU time grows with its square)
    epochs: 25                 # FaultData epochs
    batch: 16                  # images per step
    snap_imgsz: 128            # px for the SnapData fine-tune and the feature extraction
    snap_epochs: 10            # SnapData fine-tune epochs (starts from the FaultData weights)
    baselines: []              # also train these variants for the perception table, e.g. [det, seg] (YOLOv11, YOLOv11-seg rows)
    overrides: [train.warmup_min_steps=30]  # --set items for both trainings: ultralytics' >= 100 warm-up steps would be 10 of 25 epochs here
  grasp_train:                 # MobileNetV3-Small
    imgsz: 96                  # px; the paper uses 224
    epochs: 25                 # epochs over the grasp train split
    batch: 32                  # images per step
    overrides: [train.ema=true, train.ema_tau=100]  # --set items: EMA weights validate steadier on small data
  slip_train:                  # the paper's LSTM
    epochs: 30                 # epochs over the (oversampled) training windows
    batch: 64                  # windows per step
    overrides: []              # --set items for configs/slip.yaml
  simulate:
    cycles: 300                # simulated cycles for the cycle-time table (confusion-matrix classifiers)
    trials: 40                 # trials per scenario for the success-rate table on the trained models
    snap_in_loop: true         # the slip decision runs the whole chain: rendered snap-off frames → SnapData SRR-Net → 7 features → LSTM (false: ground-truth features, faster)
    approach_in_loop: true     # the compensation stage measured: rendered RGB-D approach frames → FaultData SRR-Net → tracker → depth → Δ → decision (false: not run)
    approach_cycles: 40        # simulated cycles of that measurement (half misaligned, half aligned)

paper:
  seed: 0                                            # as in quick
  device: cuda                                       # the paper profile is meant for a GPU
  fault: {train: 2954, val: 779, size: 640x480}      # the paper's FaultData split
  snap: {train: 691, val: 297, size: 640x480}        # the paper's SnapData split
  grasp: {train: 786, val: 337, size: 640x480}       # the paper's GraspData (7:3 of 1123)
  slip: {train: 153, val: 65, size: 160x120}         # sequences; ~2,800 windows like the paper's 2,838
  srrnet: {arch: yolo11, model: n, imgsz: 640, epochs: 100, batch: 16, snap_imgsz: 640, snap_epochs: 50, baselines: [det, seg], overrides: []}  # ultralytics-like budgets
  grasp_train: {imgsz: 224, epochs: 60, batch: 32, overrides: [train.ema=true]}  # torchvision's MobileNetV3 input size
  slip_train: {epochs: 100, batch: 64, overrides: []}  # windows per step as in quick
  simulate: {cycles: 2000, trials: 300, snap_in_loop: true, approach_in_loop: true, approach_cycles: 200}  # both chains measured
