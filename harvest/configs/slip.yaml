# Slip classifier defaults (SPEC §5). Every key: unit and reason. Override with --set a.b=value.
# The network itself is fixed to the paper's (LSTM 7→64, 5 layers; classifiers/slip.py).

data:
  window: 5               # frames: the LSTM sees the last 5 frames (paper)
  horizon: 3              # frames: a window is labelled from the state of the next 3 frames (paper)
  label_rule: max         # max | last | majority over the next `horizon` labels; max = most severe (SPEC §5 Decision)
  val_fraction: 0.3       # share of sequences (or, paper protocol, of each class's windows) held out: paper's 7:3
  oversample: true        # random oversampling of minority classes in the training split (paper: 157 slipping vs 1962 slipped)
  oversample_target: 1.0  # each minority class is copied up to this fraction of the majority count; 1.0 = full balance (paper)
  paper_protocol: false   # true = oversample BEFORE a per-class 7:3 split as the paper did; duplicates leak into validation

train:
  epochs: 40              # passes over the oversampled training windows; ~3k windows train in seconds per epoch on CPU
  batch: 64               # windows per optimizer step
  optimizer: adam         # adam | adamw | sgd; Adam suits a small LSTM on standardised inputs
  lr: 0.001               # base learning rate (Adam's default)
  weight_decay: 0.0       # L2 penalty; the paper's dropout (0.2 / 0.3) already regularises
  momentum: 0.9           # sgd only
  schedule: cosine        # cosine | linear | constant decay per optimizer step after warm-up
  warmup_epochs: 1        # epochs of linear LR warm-up: keeps the first steps of a 5-layer LSTM stable
  final_lr_fraction: 0.01 # LR at the last step as a fraction of `lr`
  label_smoothing: 0.0    # cross-entropy label smoothing; 0 = the plain loss of the paper
  grad_clip: 1.0          # max gradient L2 norm; LSTMs occasionally produce gradient spikes
  max_bad_steps: 5        # non-finite steps in a row before the epoch is rolled back
  seed: 0                 # seeds the split, the oversampling, the init, dropout and the data order
  deterministic: false    # torch deterministic kernels (CPU runs are bit-exact with a seed anyway)
  device: auto            # auto (first GPU, else CPU; printed) | cpu | cuda | cuda:N; the model is tiny, the CPU is usually fast enough
