# Grasp classifier (SPEC §4): MobileNetV3-Small on micro-camera frames, 3 classes
# (0 ripe held, 1 empty grasp, 2 unripe held). Override any key with --set a.b=value.

model:
  name: grasp_mobilenet_v3_small   # registry name; torchvision mobilenet_v3_small(num_classes=3)
  dropout: 0.2                     # probability; classifier-head dropout (torchvision's default)
  bn_momentum: 0.1                 # BatchNorm running-stat momentum; torchvision's 0.01 needs ~1000s of steps, small data has 100s

train:
  epochs: 30                 # passes over train/; a few hundred frames converge in well under 30
  imgsz: 224                 # pixels (square input side); paper/torchvision size, 96-128 is CPU-friendly
  batch: 32                  # images per optimizer step
  device: auto               # auto (the first GPU, else the CPU; printed) | cpu | cuda | cuda:N
  seed: 0                    # integer; seeds python, numpy, torch and the data order
  deterministic: false       # true: torch.use_deterministic_algorithms (slower, exact on GPU too)
  workers: 0                 # DataLoader processes; 0 = main process (small data, exact resume either way)
  optimizer: adamw           # adamw | rmsprop (torchvision MobileNetV3 recipe: alpha 0.9, eps 0.0316, momentum 0.9)
  lr: 0.001                  # base learning rate per step; the rmsprop recipe used 0.064 at batch 1024 (scale linearly)
  weight_decay: 0.01         # decoupled (AdamW) or L2 (RMSprop; the recipe used 0.00001)
  momentum: 0.9              # RMSprop momentum (unused by AdamW)
  schedule: cosine           # cosine | linear | constant, stepped per optimizer step
  warmup_epochs: 1.0         # epochs of linear LR warm-up (fresh heads on a pretrained body need it)
  final_lr_fraction: 0.01    # share of lr left at the last step
  label_smoothing: 0.0       # cross-entropy target smoothing (0 = off; labels are clean by the labelling rule)
  grad_clip: 10.0            # max gradient L2 norm; <= 0 disables clipping
  max_bad_steps: 5           # NaN/inf steps in a row before rolling back to the epoch's start
  amp: true                  # mixed precision, used on CUDA only (CPU always trains in float32)
  ema: false                 # keep an exponential moving average of the weights (evaluated and saved)
  ema_decay: 0.9999          # asymptotic EMA decay per step
  ema_tau: 2000.0            # steps for the EMA decay ramp (short runs want ~ steps/5)
  precise_bn: 512            # images; before each evaluation the BatchNorm statistics are recomputed on up to this many un-augmented training frames (0 = off): running averages lag the weights early on and left validation at one class for 10 epochs on 90 frames
  balanced_sampling: false   # draw classes equally often (with replacement) instead of shuffling

augment:                     # colour-honest: no hue/saturation jitter, ripe vs unripe is a colour decision
  fliplr: 0.5                # probability of a horizontal flip (the gripper is left-right symmetric)
  flipud: 0.0                # probability of a vertical flip (the camera looks up: off by default)
  scale_min: 0.8             # share of the side; random square crop of 80-100 % resized back (0.8 = +-20 % zoom)
  brightness: 0.2            # max relative brightness change, same factor on every channel
  contrast: 0.2              # max relative contrast change around the grey mean
  cache: true                # keep resized frames in memory after the first epoch (RAM, not disk)
