# SRR-Net defaults (SPEC §2). Every key: unit and reason. Override with --set a.b=value.

model:
  arch: yolo11        # yolo11 | yolo26: the paper's YOLO11 SRR-Net (srrnet_n, NMS) or the end-to-end YOLO26 one (srrnet26_n: no NMS, no DFL; srrnet/model26.py)
  scale: n            # n | s | m: depth/width/max-channel multipliers, the same for both families (model.py SCALES)
  variant: srr        # srr | seg | det: srr adds the ripeness branch, det drops masks and ripeness
  reg_max: 16         # DFL bins per box side (distances 0..15 in stride units), as YOLO11; yolo26 ignores it (direct distances, reg_max 1)
  num_masks: 32       # mask prototypes / coefficients per instance, as YOLO11-seg
  ripeness_max: 1.1   # upper end of the ripeness range (score in [0, 1.1], SPEC §2); head output = sigmoid * this

loss:
  box: 7.5            # CIoU gain (YOLO11 default)
  cls: 0.5            # BCE classification gain (YOLO11 default)
  dfl: 1.5            # distribution focal loss gain (YOLO11 default)
  l1: 1.5             # yolo26 (reg_max 1, no DFL): gain of the L1 on box distances / image size (ultralytics uses its dfl gain)
  semantic: 7.5       # yolo26 seg/srr: gain of the semantic branch's BCE + Dice (ultralytics applies its box gain)
  mask: 7.5           # mask BCE gain, YOLO11-seg's box gain applied to masks (ultralytics default 7.5)
  ripeness: 5.0       # L1 gain: MAE on [0, 1.1] is ~10x smaller than a CIoU loss, so lift it near the box term
  topk: 10            # task-aligned assigner: candidates per GT
  alpha: 0.5          # assigner: exponent of the class score in the alignment metric
  beta: 6.0           # assigner: exponent of the overlap in the alignment metric
  overlap: ciou       # ciou | iou: the assigner's overlap; CIoU clamped at 0 is what ultralytics ranks anchors by
  min_box_side: null  # px; GT sides below it are widened for the assigner's candidate choice (0: off). null: by family, 16 for yolo26 (ultralytics 8.4), 0 for the paper's yolo11
  mask_assign: null   # seg/srr: the assigner's overlap = mean of box CIoU and predicted-mask IoU (true/false). null: by family, on for yolo26 (ultralytics 8.4's YOLO26-seg), off for yolo11
  topk_o2o: 7         # yolo26 one-to-one branch: assigner candidates per GT (YOLO26's E2E loss)
  topk2_o2o: 1        # yolo26 one-to-one branch: positives kept per GT after conflicts (1: one anchor per object, no NMS)
  o2m_start: 0.8      # yolo26 ProgLoss: one-to-many weight in the first epoch (one-to-one gets 1 - it)
  o2m_end: 0.1        # yolo26 ProgLoss: one-to-many weight in the last epoch, reached linearly
  ripeness_weighting: constant  # yolo26 srr: constant (both branches' ripeness L1 at full gain throughout: the backbone keeps YOLO11's ripeness gradient) | progloss (weighted w / 1 - w like the other parts; ripeness MAE 0.155 vs 0.137, docs/yolo26_training.md)

postprocess:
  conf: 0.25          # minimum class score kept after decoding (ultralytics predict default)
  iou: 0.7            # NMS IoU threshold (class-aware), as YOLO11
  max_det: 300        # detections kept per image after NMS
  ripe_threshold: 0.8 # ripeness >= this → ripe (SPEC §2 Decision)

augment:              # training augmentations (harvest/datasets/transforms.py); validation only letterboxes
  mosaic: 1.0         # probability of a 4-image mosaic: more instances and scales per batch
  degrees: 0.0        # max rotation, degrees: the arm camera is mounted level, plants grow upright
  translate: 0.1      # max shift, fraction of the image size
  scale: 0.5          # scale gain range 1 ± scale: fruit distance to the camera varies
  shear: 0.0          # max shear, degrees: a fixed pinhole camera does not shear
  fliplr: 0.5         # probability of a horizontal flip: the bed looks the same mirrored
  flipud: 0.0         # probability of a vertical flip: off, fruit hang down and the gripper comes from below
  hsv_h: 0.0          # hue jitter, fraction of the hue circle: OFF because ripeness is read from colour (a hue shift relabels red as orange)
  hsv_s: 0.7          # saturation gain range 1 ± hsv_s: camera and lighting differences
  hsv_v: 0.4          # brightness gain range 1 ± hsv_v: day, overcast, LED and night lighting
  min_area: 8.0       # px² at the output size: smaller visible remnants of clipped instances are dropped

train:                # harvest train srrnet (srrnet/train.py); command-line options set these keys
  epochs: 100         # passes over the train split; YOLO11 trains 100+ from scratch, fine-tuning needs fewer
  imgsz: 640          # px, side of the square network input (multiple of 32); the paper's camera is 640x480
  batch: 16           # images per batch over all processes (DDP splits it across GPUs)
  nbs: null           # images per optimizer step (nominal batch): null = batch, a step per batch (harvest's default); 64 = ultralytics' default, gradients of round(nbs/batch) batches are accumulated
  device: auto        # auto (the first GPU, else the CPU; printed) | cpu | cuda | cuda:N; under torchrun each process takes cuda:<LOCAL_RANK>
  seed: 0             # seeds init, augmentation and data order: same seed on CPU, bit-identical weights
  workers: 0          # DataLoader worker processes (0: load in the main process; robot PCs have few cores)
  deterministic: false  # torch deterministic kernels (exact on GPU too, slower); CPU runs are exact anyway
  optimizer: auto     # auto | sgd | adamw | musgd. auto: AdamW at lr 0.002·5/(4+nc) for short runs (< 10000 steps), else SGD 0.01 (yolo11) / MuSGD 0.01 (yolo26), as YOLO does
  lr: 0.01            # base learning rate for sgd/adamw chosen explicitly (auto picks its own, see above)
  momentum: 0.937     # SGD momentum / AdamW beta1 (YOLO11 default; auto+AdamW uses 0.9)
  muon_scale: 0.2     # musgd: LR factor of the Muon (orthogonalised) update on conv/linear weights (YOLO26: 0.2)
  muon_sgd_scale: 1.0 # musgd: LR factor of the SGD update those weights get besides (YOLO26: 1.0)
  muon_head_lr_gain: 3.0  # musgd: LR multiplier of the class and semantic branches (YOLO26 boosts them 3x)
  weight_decay: 0.0005  # L2 on conv/linear weights only; BatchNorm weights and all biases get none
  warmup_epochs: 3.0  # epochs of linear LR warm-up (at most epochs - 1, at least warmup_min_steps steps): avoids early BN/loss blow-ups
  warmup_min_steps: 0  # optimizer steps of warm-up at least (0: off, as ultralytics 8.4; its <= 8.3 used 100, which on a 170-step real-photo run kept the rate high into epoch 6: docs/training.md)
  warmup_shape: into_decay  # into_decay: the decay runs from step 0 and the warm-up ramps toward it (ultralytics' form) | before_decay: warm up to lr, then decay (harvest <= 0.4; its validation collapsed after the warm-up on real photos, docs/training.md)
  schedule: linear    # linear | cosine | constant decay after warm-up (YOLO11 default: linear)
  final_lr_fraction: 0.01  # LR at the last step as a fraction of the base LR (YOLO11 lrf 0.01)
  ema: true           # keep an exponential moving average of the weights; validated and saved as best
  precise_bn: 256     # images; after every epoch the saved (EMA) weights' BatchNorm statistics are recomputed on up to this many training images, augmented as that epoch trained on them (0 = off: the running averages, as ultralytics keeps them). On real photos the running averages lagged the weights: one epoch's weights scored 0.004 strawberry box mAP50-95 with them and 0.59 with recomputed ones (docs/training.md, benchmarks/bn_probe.py)
  ema_decay: 0.9999   # asymptotic EMA decay per step (YOLO default)
  ema_tau: 2000.0     # steps of the EMA decay ramp: early weights change fast, the average must follow
  amp: true           # mixed precision on CUDA (ignored on CPU, where it is slower and not exact)
  grad_clip: 10.0     # max L2 norm of all gradients (YOLO11 clips at 10): one bad batch cannot wreck the run
  max_bad_steps: 5    # non-finite losses in a row before rolling back to the epoch's start
  close_mosaic: 10    # final epochs without mosaic: the model ends on whole, undistorted images like at inference
  patience: 0         # epochs: stop after this many validated epochs without a fitness improvement (0: off; ultralytics' patience, default 100 there)
  save_period: 0      # epochs: also keep weights/epoch<N>.pt every N epochs (weights and EMA, no optimizer state; 0: off; ultralytics' save_period) — e.g. to score each epoch's weights afterwards (benchmarks/bn_probe.py)
  cache: true         # reuse the label cache (.harvest-cache.npz beside labels/); images are always read lazily

val:                  # per-epoch validation during training and harvest eval srrnet (srrnet/val.py)
  conf: 0.001         # score threshold for mAP: low, so the PR curve reaches high recall (YOLO's val default)
  iou: 0.7            # NMS IoU threshold, as YOLO11 validation
  max_det: 300        # detections per image kept after NMS
  multi_label: true   # an anchor may give one detection per class above conf (YOLO val): higher recall
  batch: 16           # images per forward pass in validation
  max_images_cpu: 200 # per-epoch validation on CPU uses at most this many val images (0: all); eval srrnet uses all
  every: 1            # validate every N epochs (and always the last); other epochs repeat the last metrics
  one_to_many: false  # YOLO26 family: also score the one-to-many head with NMS each epoch (val_o2m_* columns; a second pass), as ultralytics 8.4 validates YOLO26 by default
