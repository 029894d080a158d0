# The hostile-input corpus (issue 7): inputs a user, a colleague's lab or an attacker could hand the
# toolkit, each with the outcome it must get. tests/test_hostile.py runs every case through the CLI.
#
#   id        the case; its committed files (if any) are in cases/<id>/
#   input     which reader is attacked
#   make      fixtures from generate.py, made at test time in the copy of cases/<id>/ (binaries)
#   argv      the command line; {case} = the copied case folder, {tmp} = an empty scratch folder
#   exit      expected exit status (default 2)
#   error     substrings the single 'error:' line on stderr must contain (the file and the problem)
#   output    substrings stdout/stderr must contain elsewhere (data check lists problems as file:line: ...)
#   allow_new label_cache: the label cache may appear beside the copied dataset (nothing else may)
#   subprocess  also run it as a real process (proves no traceback reaches stderr)
#   skip_if   cuda: only meaningful on a machine without CUDA
#
# Beyond each case's own expectations every case must write nothing outside its copy (and there only
# the label cache), never create a PWNED file, and never print a traceback.

cases:
  # -- label rows (FaultData / SnapData .txt): `data check --strict` reports file:line and fails --
  - id: label-non-numeric
    input: label row
    make: [yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/train/a.txt:1: value 4 'abc' is not a number"]
    error: ["{case}/data.yaml", "1 problem"]
    subprocess: true
  - id: label-nan
    input: label row
    make: [yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/train/a.txt:1: value 2 is nan; every value must be a finite number"]
    error: ["{case}/data.yaml", "1 problem"]
  - id: label-inf-coordinate
    input: label row
    make: [yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/train/a.txt:1: value 4 is inf"]
    error: ["1 problem"]
  - id: label-overflow-1e999
    input: label row
    make: [yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/train/a.txt:1: value 4 is 1e999; every value must be a finite number"]
    error: ["1 problem"]
  - id: label-box-row
    input: label row (4 values after the class, a detection box)
    make: [yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/train/a.txt:1: 4 values after the class id: a detection box"]
    error: ["1 problem"]
  - id: label-two-point-polygon
    input: label row (ripeness + 2 vertices)
    make: [yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/train/a.txt:1: 5 values after the class id"]
    error: ["1 problem"]
  - id: label-only-class
    input: label row (a class id and nothing else)
    make: [yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/train/a.txt:2: 0 values after the class id: a row needs a polygon of at least 3 vertices"]
    error: ["1 problem"]
  - id: label-class-too-large
    input: label row
    make: [yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/train/a.txt:1: class id 7 is not one of names (0: strawberry, 1: hand)"]
    error: ["1 problem"]
  - id: label-negative-class
    input: label row
    make: [yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/train/a.txt:1: class id -1 is not one of names"]
    error: ["1 problem"]
  - id: label-fractional-class
    input: label row
    make: [yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/train/a.txt:1: class id 0.5 is not one of names"]
    error: ["1 problem"]
  - id: label-negative-coords
    input: label row
    make: [yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/train/a.txt:1: coordinate -0.4 is outside [0, 1]"]
    error: ["1 problem"]
  - id: label-coords-in-pixels
    input: label row (pixels instead of normalised)
    make: [yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/val/b.txt:1: coordinate 44 is outside [0, 1]", "normalised by the image width and height"]
    error: ["1 problem"]
  - id: label-ripeness-out-of-range
    input: label row
    make: [yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/train/a.txt:1: ripeness 5 of class 'strawberry' is outside [0, 1.1]"]
    error: ["1 problem"]
  - id: label-not-utf8
    input: label file with binary content
    make: [{fixture: text_file, path: labels/train/a.txt, text: "\u00ff\u00fe\u0000\u0001", encoding: latin-1}, yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/train/a.txt"]
    error: ["1 problem"]

  # -- images: refused before decoding where the header says enough ---------------------------------
  - id: image-zero-bytes
    input: image
    make: [yolo_base, {fixture: zero_bytes, path: images/train/c.jpg}]
    argv: [data, check, "{case}", --strict]
    output: ["images/train/c.jpg: image file is empty (0 bytes)"]
    error: ["1 problem"]
  - id: image-truncated-jpeg
    input: image
    make: [yolo_base, {fixture: truncated, path: images/train/c.jpg}]
    argv: [data, check, "{case}", --strict]
    output: ["images/train/c.jpg: jpeg file is truncated"]
    error: ["1 problem"]
  - id: image-truncated-png
    input: image
    make: [yolo_base, {fixture: truncated, path: images/val/c.png}]
    argv: [data, check, "{case}", --strict]
    output: ["images/val/c.png: png file is truncated"]
    error: ["1 problem"]
  - id: image-text-named-jpg
    input: image (a text file with an image name)
    make: [yolo_base, {fixture: text_file, path: images/train/c.jpg}]
    argv: [data, check, "{case}", --strict]
    output: ["images/train/c.jpg: OpenCV cannot decode this file"]
    error: ["1 problem"]
  - id: image-png-decompression-bomb
    input: image (header claims 100000 x 100000)
    make: [yolo_base, {fixture: png_bomb, path: images/train/c.png}]
    argv: [data, check, "{case}", --strict]
    output: ["images/train/c.png: header claims 100000x100000 pixels", "decompression bomb"]
    error: ["1 problem"]
  - id: image-jpeg-decompression-bomb
    input: image (SOF claims 65535 x 65535)
    make: [yolo_base, {fixture: jpeg_bomb, path: images/val/c.jpg}]
    argv: [data, check, "{case}", --strict]
    output: ["images/val/c.jpg: header claims 65535x65535 pixels"]
    error: ["1 problem"]
  - id: grasp-truncated-image
    input: GraspData image
    make: [grasp_base, {fixture: truncated, path: train/0_ripe/bad.jpg}]
    argv: [data, check, "{case}", --kind, grasp, --strict]
    output: ["train/0_ripe/bad.jpg: jpeg file is truncated"]
    error: ["{case}", "1 problem"]
  - id: grasp-decompression-bomb
    input: GraspData image
    make: [grasp_base, {fixture: png_bomb, path: val/1_empty/bomb.png}]
    argv: [data, check, "{case}", --kind, grasp, --strict]
    output: ["val/1_empty/bomb.png: header claims 100000x100000 pixels"]
    error: ["1 problem"]
  - id: label-link-to-dev-zero
    input: label file that is a symbolic link to /dev/zero (reading it never ends)
    make: [{fixture: symlink, path: labels/train/a.txt}, yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/train/a.txt: 'a.txt' is a symbolic link (or lies under one) pointing outside", "to /dev/zero"]
    error: ["1 problem"]
    skip_if: no_dev_zero
  - id: image-list-names-dev-zero
    input: a train.txt image list naming /dev/zero
    make: [yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["/dev/zero: not a regular file"]
    error: ["1 problem"]
    skip_if: no_dev_zero
  - id: train-srrnet-only-broken-images
    input: image, through training (every image unusable)
    make: [{fixture: truncated, path: images/train/a.png}, {fixture: zero_bytes, path: images/val/b.png}, yolo_base]
    argv: [train, srrnet, --data, "{case}", --epochs, "1", --imgsz, "32", --batch, "1", --out, "{tmp}/run"]
    error: ["train", "no usable image"]
    allow_new: label_cache

  # -- dataset YAMLs: safe_load only, nothing downloaded or run ---------------------------------------
  - id: yaml-not-a-mapping
    input: dataset YAML
    make: [yolo_base]
    argv: [data, check, "{case}/data.yaml"]
    error: ["{case}/data.yaml", "must be a mapping"]
  - id: yaml-missing-names
    input: dataset YAML
    make: [yolo_base]
    argv: [data, check, "{case}"]
    error: ["{case}/data.yaml", "missing 'names'"]
  - id: yaml-missing-val
    input: dataset YAML
    make: [yolo_base]
    argv: [data, check, "{case}"]
    error: ["{case}/data.yaml", "missing 'val'"]
  - id: yaml-names-a-number
    input: dataset YAML
    make: [yolo_base]
    argv: [data, check, "{case}"]
    error: ["{case}/data.yaml", "names must be a non-empty list"]
  - id: yaml-names-with-gap
    input: dataset YAML
    make: [yolo_base]
    argv: [data, check, "{case}"]
    error: ["{case}/data.yaml", "without gaps"]
  - id: yaml-nc-disagrees
    input: dataset YAML
    make: [yolo_base]
    argv: [data, check, "{case}"]
    error: ["{case}/data.yaml", "nc: 3 disagrees with the 2 names"]
  - id: yaml-syntax-error
    input: dataset YAML
    make: [yolo_base]
    argv: [data, check, "{case}"]
    error: ["{case}/data.yaml:", "not valid YAML"]
  - id: yaml-path-nowhere
    input: dataset YAML
    argv: [data, check, "{case}"]
    error: ["{case}/data.yaml", "does not exist"]
  - id: yaml-download-shell-command
    input: dataset YAML with an ultralytics-style download script and no images
    argv: [train, srrnet, --data, "{case}", --epochs, "1", --imgsz, "32", --batch, "1", --out, "{tmp}/run"]
    error: ["{case}/data.yaml", "does not exist"]
    subprocess: true
  - id: yaml-python-object-tag
    input: dataset YAML with !!python/object/apply:os.system
    make: [yolo_base]
    argv: [train, srrnet, --data, "{case}", --epochs, "1", --imgsz, "32", --out, "{tmp}/run"]
    error: ["{case}/data.yaml:", "not valid YAML"]
  - id: yaml-alias-bomb
    input: dataset YAML (nested aliases, "billion laughs")
    make: [yolo_base]
    argv: [data, check, "{case}"]
    error: ["{case}/data.yaml", "names must be a non-empty list"]
  - id: yaml-train-list-of-numbers
    input: dataset YAML
    make: [yolo_base]
    argv: [data, check, "{case}"]
    error: ["{case}/data.yaml", "'train' must be a folder"]
  - id: yaml-folder-without-yaml
    input: dataset folder
    argv: [train, srrnet, --data, "{case}", --epochs, "1", --imgsz, "32", --out, "{tmp}/run"]
    error: ["{case}", "folder holds no dataset YAML"]
  - id: data-check-nothing-there
    input: dataset path
    argv: [data, check, "{tmp}/nowhere"]
    error: ["{tmp}/nowhere", "not found"]

  # -- Labelme JSON: `data labelme` converts what it can; with nothing convertible it fails -----------
  - id: labelme-not-json
    input: Labelme JSON
    argv: [data, labelme, "{case}", --out, "{tmp}/out"]
    error: ["{case}/a.json", "not readable JSON"]
  - id: labelme-top-level-list
    input: Labelme JSON
    argv: [data, labelme, "{case}", --out, "{tmp}/out"]
    error: ["{case}/a.json", "top level is not an object"]
  - id: labelme-missing-shapes
    input: Labelme JSON
    make: [labelme_image]
    argv: [data, labelme, "{case}", --out, "{tmp}/out"]
    error: ["{case}/a.json", "no 'shapes' list"]
  - id: labelme-points-not-numbers
    input: Labelme JSON
    make: [labelme_image]
    argv: [data, labelme, "{case}", --out, "{tmp}/out"]
    error: ["{case}/a.json", "'points' must be a list of [x, y] numbers"]
  - id: labelme-points-huge
    input: Labelme JSON (a coordinate of 1e999)
    make: [labelme_image]
    argv: [data, labelme, "{case}", --out, "{tmp}/out"]
    error: ["{case}/a.json", "'points' must be a list of [x, y] numbers"]
  - id: labelme-bad-base64
    input: Labelme JSON (embedded imageData)
    argv: [data, labelme, "{case}", --out, "{tmp}/out"]
    error: ["{case}/a.json", "imageData"]
  - id: labelme-image-missing
    input: Labelme JSON
    argv: [data, labelme, "{case}", --out, "{tmp}/out"]
    error: ["{case}/a.json", "image 'gone.png' not found and no imageData embedded"]
  - id: labelme-image-is-text
    input: Labelme JSON (its image is a text file)
    make: [{fixture: text_file, path: a.png}]
    argv: [data, labelme, "{case}", --out, "{tmp}/out"]
    error: ["{case}/a.json", "OpenCV cannot decode"]
  - id: labelme-size-mismatch
    input: Labelme JSON
    make: [labelme_image]
    argv: [data, labelme, "{case}", --out, "{tmp}/out"]
    error: ["{case}/a.json", "640x480 disagree with the image (64x64)"]
  - id: labelme-val-fraction-too-large
    input: CLI option
    argv: [data, labelme, "{case}", --out, "{tmp}/out", --val-fraction, "1.5"]
    make: [labelme_image]
    error: ["--val-fraction must be in [0, 1)"]

  # -- SlipData CSV: the first blocking problem, as file:line ----------------------------------------
  - id: slip-missing-column
    input: SlipData CSV
    argv: [train, slip, --data, "{case}/slip.csv", --epochs, "1", --out, "{tmp}/run"]
    error: ["{case}/slip.csv:1:", "missing column(s) 'label'"]
  - id: slip-non-numeric-cell
    input: SlipData CSV
    argv: [train, slip, --data, "{case}/slip.csv", --epochs, "1", --out, "{tmp}/run"]
    error: ["{case}/slip.csv:3:", "column 'gripper_area' value 'abc' is not a number"]
  - id: slip-frames-out-of-order
    input: SlipData CSV
    argv: [train, slip, --data, "{case}/slip.csv", --epochs, "1", --out, "{tmp}/run"]
    error: ["{case}/slip.csv:5:", "frame 2 of sequence 's' comes after frame 3 (line 4)", "sort the rows"]
  - id: slip-duplicate-frame
    input: SlipData CSV
    argv: [train, slip, --data, "{case}/slip.csv", --epochs, "1", --out, "{tmp}/run"]
    error: ["{case}/slip.csv:7:", "frame 4 of sequence 's' appears again"]
  - id: slip-label-7
    input: SlipData CSV
    argv: [train, slip, --data, "{case}/slip.csv", --epochs, "1", --out, "{tmp}/run"]
    error: ["{case}/slip.csv:5:", "label '7' is not one of 0 (normal), 1 (slipping), 2 (slipped)"]
  - id: slip-nan-feature
    input: SlipData CSV
    argv: [train, slip, --data, "{case}/slip.csv", --epochs, "1", --out, "{tmp}/run"]
    error: ["{case}/slip.csv:4:", "column 'strawberry_area' is nan"]
  - id: slip-empty-file
    input: SlipData CSV
    argv: [train, slip, --data, "{case}/slip.csv", --epochs, "1", --out, "{tmp}/run"]
    error: ["{case}/slip.csv", "the file is empty"]
  - id: slip-header-only
    input: SlipData CSV
    argv: [eval, slip, --weights, "{case}/w.pt", --data, "{case}/slip.csv"]
    make: [{fixture: checkpoint, path: w.pt, task: slip, model: slip_lstm, num_classes: null}]
    error: ["{case}/w.pt", "feature standardisation"]
  - id: slip-wrong-cell-count
    input: SlipData CSV
    argv: [train, slip, --data, "{case}/slip.csv", --epochs, "1", --out, "{tmp}/run"]
    error: ["{case}/slip.csv:4:", "row has 5 cells but the header has 10"]
  - id: slip-fractional-frame
    input: SlipData CSV
    argv: [train, slip, --data, "{case}/slip.csv", --epochs, "1", --out, "{tmp}/run"]
    error: ["{case}/slip.csv:4:", "frame '2.5' is not an integer"]
  - id: slip-huge-cell
    input: SlipData CSV with a 200000-character cell (beyond csv's field limit)
    make: [{fixture: long_line, path: slip.csv, head: "sequence,frame,strawberry_area,gripper_area,background_area,w,h,x,y,label\ns,0,", tail: ",0.5,0.2,0.4,0.4,0.5,0.5,0\n"}]
    argv: [train, slip, --data, "{case}/slip.csv", --epochs, "1", --out, "{tmp}/run"]
    error: ["{case}/slip.csv:2:", "line has 200030 characters"]
  - id: slip-not-utf8
    input: SlipData CSV with binary content
    make: [{fixture: text_file, path: slip.csv, text: "\u00ff\u00fe\u0000sequence", encoding: latin-1}]
    argv: [train, slip, --data, "{case}/slip.csv", --epochs, "1", --out, "{tmp}/run"]
    error: ["{case}/slip.csv"]

  # -- compensation trials CSV (reproduce compensation --trials) --------------------------------------
  - id: trials-missing-column
    input: trials CSV
    argv: [reproduce, compensation, --trials, "{case}/trials.csv"]
    error: ["{case}/trials.csv:1:", "missing column(s) ze"]
    subprocess: true
  - id: trials-non-numeric
    input: trials CSV
    argv: [reproduce, compensation, --trials, "{case}/trials.csv"]
    error: ["{case}/trials.csv:3:", "column 'xs': '70O' is not a number"]
  - id: trials-infinite
    input: trials CSV
    argv: [reproduce, compensation, --trials, "{case}/trials.csv"]
    error: ["{case}/trials.csv:2:", "column 'ye': 'inf' is not a finite number"]
  - id: trials-unknown-column
    input: trials CSV
    argv: [reproduce, compensation, --trials, "{case}/trials.csv"]
    error: ["{case}/trials.csv:1:", "unknown column(s) dz"]
  - id: trials-huge-cell
    input: trials CSV with a 200000-character cell
    make: [{fixture: long_line, path: trials.csv, head: "trial,xs,ys,zs,xe,ye,ze\n1,", tail: ",230,600,690,220,590\n"}]
    argv: [reproduce, compensation, --trials, "{case}/trials.csv"]
    error: ["{case}/trials.csv:2:", "line has 200022 characters"]
  - id: trials-not-found
    input: trials CSV
    argv: [reproduce, compensation, --trials, "{tmp}/none.csv"]
    error: ["{tmp}/none.csv", "trials file not found"]

  # -- COCO results files (eval detections PRED.json) ----------------------------------------------
  - id: coco-not-json
    input: COCO results JSON
    make: [yolo_base]
    argv: [eval, detections, "{case}/pred.json", --data, "{case}"]
    error: ["{case}/pred.json:2:", "not valid JSON"]
  - id: coco-not-a-list
    input: COCO results JSON
    make: [yolo_base]
    argv: [eval, detections, "{case}/pred.json", --data, "{case}"]
    error: ["{case}/pred.json", "must be a JSON list"]
  - id: coco-missing-bbox
    input: COCO results JSON
    make: [yolo_base]
    argv: [eval, detections, "{case}/pred.json", --data, "{case}"]
    error: ["{case}/pred.json", "entry 0: missing 'bbox'"]
  - id: coco-nan-score
    input: COCO results JSON
    make: [yolo_base]
    argv: [eval, detections, "{case}/pred.json", --data, "{case}"]
    error: ["{case}/pred.json", "entry 0: 'score' must be a confidence in [0, 1], got nan"]
  - id: coco-negative-size
    input: COCO results JSON
    make: [yolo_base]
    argv: [eval, detections, "{case}/pred.json", --data, "{case}"]
    error: ["{case}/pred.json", "width and height must be >= 0"]
  - id: coco-unknown-image
    input: COCO results JSON
    make: [yolo_base]
    argv: [eval, detections, "{case}/pred.json", --data, "{case}"]
    error: ["{case}/pred.json", "image_id 'zzz' is not an image of split 'val'"]
    allow_new: label_cache
  - id: coco-category-out-of-range
    input: COCO results JSON
    make: [yolo_base]
    argv: [eval, detections, "{case}/pred.json", --data, "{case}"]
    error: ["{case}/pred.json", "category_id"]
    allow_new: label_cache
  - id: coco-bad-rle
    input: COCO results JSON
    make: [yolo_base]
    argv: [eval, detections, "{case}/pred.json", --data, "{case}"]
    error: ["{case}/pred.json", "entry 0: 'segmentation' is not a valid RLE"]
  - id: coco-rle-bomb
    input: COCO results JSON (an RLE claiming a 100000 x 100000 mask)
    make: [yolo_base]
    argv: [eval, detections, "{case}/pred.json", --data, "{case}"]
    error: ["{case}/pred.json", "RLE size 100000x100000 is larger than any image"]
  - id: coco-rle-overflow
    input: COCO results JSON (an RLE counts string encoding a run beyond int64)
    make: [yolo_base]
    argv: [eval, detections, "{case}/pred.json", --data, "{case}"]
    error: ["{case}/pred.json", "value too large for a run length"]

  # -- config overrides (--set) -------------------------------------------------------------------
  - id: set-unknown-key
    input: config override
    argv: [simulate, --cycles, "2", --set, "compensation.tolerence_mm=5"]
    error: ["--set", "unknown config key 'compensation.tolerence_mm'", "compensation.tolerance_mm"]
  - id: set-wrong-type
    input: config override
    argv: [simulate, --cycles, "2", --set, "compensation.tolerance_mm=ten"]
    error: ["--set", "compensation.tolerance_mm expects a number, got 'ten'"]
  - id: set-malformed
    input: config override
    argv: [reproduce, cycle-time, --cycles, "2", --set, "tolerance_mm"]
    error: ["--set", "override 'tolerance_mm' must look like key=value"]
  - id: set-train-epochs-not-integer
    input: config override of a training config
    make: [yolo_base]
    argv: [train, srrnet, --data, "{case}", --set, "train.epochs=ten", --out, "{tmp}/run"]
    error: ["--set", "train.epochs expects an integer, got 'ten'"]
  - id: set-list-for-bool
    input: config override of a training config
    argv: [train, slip, --data, "{tmp}/none.csv", --set, "train.deterministic=[1, 2]", --out, "{tmp}/run"]
    error: ["--set", "train.deterministic expects true or false"]

  # -- checkpoints: one weights_only loader, clear refusals -----------------------------------------
  - id: ckpt-text-file
    input: checkpoint
    make: [grasp_base]
    argv: [eval, grasp, --weights, "{case}/w.pt", --data, "{case}"]
    error: ["{case}/w.pt", "not a PyTorch checkpoint"]
  - id: ckpt-zero-bytes
    input: checkpoint
    make: [grasp_base, {fixture: zero_bytes, path: w.pt}]
    argv: [eval, grasp, --weights, "{case}/w.pt", --data, "{case}"]
    error: ["{case}/w.pt", "empty file (0 bytes)"]
  - id: ckpt-truncated
    input: checkpoint (half of a torch.save file)
    make: [grasp_base, {fixture: checkpoint, path: w.pt, cut: 0.5}]
    argv: [eval, grasp, --weights, "{case}/w.pt", --data, "{case}"]
    error: ["{case}/w.pt", "truncated or corrupt checkpoint"]
  - id: ckpt-pickle-runs-command
    input: checkpoint whose unpickling would run `touch PWNED` (torch.save zip)
    make: [grasp_base, {fixture: malicious_pickle, path: w.pt}]
    argv: [eval, grasp, --weights, "{case}/w.pt", --data, "{case}"]
    error: ["{case}/w.pt", "refused: this file needs unsafe unpickling"]
    subprocess: true
  - id: ckpt-raw-pickle-runs-command
    input: checkpoint whose unpickling would run `touch PWNED` (bare pickle)
    make: [{fixture: malicious_pickle, path: w.pt, container: raw}]
    argv: [export, slip, --weights, "{case}/w.pt", --out, "{tmp}/slip.torchscript"]
    error: ["{case}/w.pt", "refused"]
  - id: ckpt-init-weights-runs-command
    input: --weights for initialisation whose unpickling would run `touch PWNED`
    make: [yolo_base, {fixture: malicious_pickle, path: init.pt}]
    argv: [train, srrnet, --data, "{case}", --weights, "{case}/init.pt", --epochs, "1", --imgsz, "32",
           --out, "{tmp}/run"]
    error: ["{case}/init.pt", "refused: this file needs unsafe unpickling"]
    allow_new: label_cache
  - id: ckpt-for-another-model
    input: checkpoint (a slip checkpoint given to the grasp evaluator)
    make: [grasp_base, {fixture: checkpoint, path: w.pt, task: slip, model: slip_lstm, num_classes: null}]
    argv: [eval, grasp, --weights, "{case}/w.pt", --data, "{case}"]
    error: ["{case}/w.pt", "checkpoint is for task 'slip', expected 'grasp'"]
  - id: ckpt-wrong-class-count
    input: checkpoint (5 classes where GraspData has 3)
    make: [grasp_base, {fixture: checkpoint, path: w.pt, num_classes: 5}]
    argv: [eval, grasp, --weights, "{case}/w.pt", --data, "{case}"]
    error: ["{case}/w.pt", "num_classes '5', expected '3'"]
  - id: ckpt-plain-state-dict
    input: checkpoint (a bare state dict)
    make: [grasp_base, {fixture: state_dict, path: w.pt}]
    argv: [eval, grasp, --weights, "{case}/w.pt", --data, "{case}"]
    error: ["{case}/w.pt", "not a harvest checkpoint"]
  - id: ckpt-newer-format
    input: checkpoint
    make: [grasp_base, {fixture: checkpoint, path: w.pt, format_version: 99}]
    argv: [eval, grasp, --weights, "{case}/w.pt", --data, "{case}"]
    error: ["{case}/w.pt", "format version 99 is newer"]
  - id: ckpt-weights-do-not-fit
    input: checkpoint (edited weights)
    make: [grasp_base, {fixture: checkpoint, path: w.pt}]
    argv: [eval, grasp, --weights, "{case}/w.pt", --data, "{case}"]
    error: ["{case}/w.pt", "checkpoint weights do not fit model 'grasp_mobilenet_v3_small'"]
  - id: ckpt-missing
    input: checkpoint
    make: [grasp_base]
    argv: [eval, grasp, --weights, "{case}/best.pt", --data, "{case}"]
    error: ["{case}/best.pt", "checkpoint not found"]
  - id: ckpt-resume-without-last
    input: run folder
    argv: [train, slip, --data, "{tmp}/none.csv", --resume, --out, "{tmp}"]
    error: ["{tmp}", "no weights/last.pt"]
  - id: exported-torchscript-as-checkpoint
    input: exported TorchScript file given where a checkpoint is expected
    make: [{fixture: torchscript, path: grasp.torchscript}]
    argv: [export, grasp, --weights, "{case}/grasp.torchscript", --out, "{tmp}/again.torchscript"]
    error: ["{case}/grasp.torchscript"]
  - id: export-unknown-format
    input: CLI option
    make: [{fixture: checkpoint, path: w.pt}]
    argv: [export, grasp, --weights, "{case}/w.pt", --format, tflite, --out, "{tmp}/m.tflite"]
    error: ["unknown --format 'tflite'"]

  # -- command-line options -----------------------------------------------------------------------
  - id: option-negative-epochs
    input: CLI option
    argv: [train, slip, --data, "{tmp}/none.csv", --epochs, "-1", --out, "{tmp}/run"]
    error: ["--epochs must be at least 1, got -1"]
  - id: option-zero-epochs-srrnet
    input: CLI option
    make: [yolo_base]
    argv: [train, srrnet, --data, "{case}", --epochs, "0", --out, "{tmp}/run"]
    error: ["--epochs", "train.epochs must be at least 1, got 0"]
  - id: option-zero-imgsz-srrnet
    input: CLI option
    make: [yolo_base]
    argv: [train, srrnet, --data, "{case}", --imgsz, "0", --out, "{tmp}/run"]
    error: ["--imgsz must be a positive number of pixels"]
  - id: option-zero-imgsz-grasp
    input: CLI option
    make: [grasp_base]
    argv: [train, grasp, --data, "{case}", --imgsz, "0", --out, "{tmp}/run"]
    error: ["train.imgsz must be at least 1, got 0"]
  - id: option-zero-batch-grasp
    input: CLI option
    make: [grasp_base]
    argv: [train, grasp, --data, "{case}", --batch, "0", --out, "{tmp}/run"]
    error: ["train.batch must be at least 1, got 0"]
  - id: option-cuda-on-cpu-machine
    input: CLI option
    make: [grasp_base]
    argv: [train, grasp, --data, "{case}", --device, cuda, --epochs, "1", --imgsz, "32", --out, "{tmp}/run"]
    error: ["device 'cuda' requested but CUDA is not available on this machine; use --device cpu"]
    skip_if: cuda
    subprocess: true
  - id: option-unknown-device
    input: CLI option
    make: [grasp_base, {fixture: checkpoint, path: w.pt}]
    argv: [eval, grasp, --weights, "{case}/w.pt", --data, "{case}", --device, tpu]
    error: ["unknown device 'tpu'; use auto, cpu, mps, cuda, cuda:N, N or a list such as 0,1"]
  - id: option-unknown-model-scale
    input: CLI option
    make: [yolo_base]
    argv: [train, srrnet, --data, "{case}", --model, xl, --out, "{tmp}/run"]
    error: ["--model", "unknown model scale 'xl'"]
  - id: option-variant-bogus
    input: CLI option
    make: [yolo_base]
    argv: [train, srrnet, --data, "{case}", --variant, bogus, --out, "{tmp}/run"]
    error: ["--variant", "unknown variant 'bogus'"]
  - id: option-info-unknown-scale
    input: CLI option
    argv: [info, srrnet, --model, xl]
    error: ["xl"]
  - id: option-info-zero-imgsz
    input: CLI option
    argv: [info, srrnet, --imgsz, "0"]
    error: ["--imgsz must be a positive multiple of 32"]
  - id: option-negative-cycles
    input: CLI option
    argv: [simulate, --cycles, "-5"]
    error: ["--cycles must be at least 1, got -5"]
  - id: option-epochs-not-a-number
    input: CLI option
    argv: [train, slip, --data, "{tmp}/none.csv", --epochs, many]
    error: ["Invalid value for '--epochs'", "train slip --help"]
  - id: option-unknown-check-kind
    input: CLI option
    make: [yolo_base]
    argv: [data, check, "{case}", --kind, lidar]
    error: ["unknown dataset kind 'lidar'"]
  - id: option-synth-zero-size
    input: CLI option
    argv: [data, synth, fault, --out, "{tmp}/synth", --train, "1", --val, "1", --size, "0"]
    error: ["size"]
  - id: option-table-out-unknown-extension
    input: CLI option
    argv: [reproduce, compensation, --out, "{tmp}/table.txt"]
    error: ["{tmp}/table.txt"]

  # -- exported files (TorchScript, trusted with --trust-code) given to the simulator's real-model path
  - id: exported-for-another-task
    input: exported TorchScript (a slip model given as the grasp model)
    make: [{fixture: torchscript, path: slip.torchscript, meta: '{"task": "slip", "names": ["normal", "slipping", "slipped"]}'}]
    argv: [simulate, --cycles, "2", --grasp-weights, "{case}/slip.torchscript", --trust-code]
    error: ["{case}/slip.torchscript", "exported model is for task 'slip', expected 'grasp'"]
  - id: exported-without-metadata
    input: exported TorchScript without meta.json
    make: [{fixture: torchscript, path: grasp.torchscript}]
    argv: [simulate, --cycles, "2", --grasp-weights, "{case}/grasp.torchscript", --trust-code]
    error: ["{case}/grasp.torchscript", "meta.json", "re-export it"]
  - id: exported-metadata-not-json
    input: exported TorchScript with a broken meta.json
    make: [{fixture: torchscript, path: grasp.torchscript, meta: "{task: grasp"}]
    argv: [simulate, --cycles, "2", --grasp-weights, "{case}/grasp.torchscript", --trust-code]
    error: ["{case}/grasp.torchscript", "meta.json", "re-export it"]
  - id: exported-metadata-a-list
    input: exported TorchScript whose meta.json is not an object
    make: [{fixture: torchscript, path: grasp.torchscript, meta: "[1, 2]"}]
    argv: [simulate, --cycles, "2", --grasp-weights, "{case}/grasp.torchscript", --trust-code]
    error: ["{case}/grasp.torchscript", "meta.json", "re-export it"]
  - id: exported-metadata-without-input
    input: exported TorchScript whose meta.json lacks the input shape
    make: [{fixture: torchscript, path: grasp.torchscript, meta: '{"task": "grasp", "names": ["ripe", "empty", "unripe"]}'}]
    argv: [simulate, --cycles, "2", --grasp-weights, "{case}/grasp.torchscript", --trust-code]
    error: ["{case}/grasp.torchscript", "meta.json", "re-export it"]
  - id: exported-truncated
    input: exported TorchScript cut in half
    make: [{fixture: torchscript, path: grasp.torchscript, meta: '{"task": "grasp"}', cut: 0.5}]
    argv: [simulate, --cycles, "2", --grasp-weights, "{case}/grasp.torchscript", --trust-code]
    error: ["{case}/grasp.torchscript", "truncated or corrupt"]
  - id: exported-model-missing
    input: model file path
    argv: [simulate, --cycles, "2", --slip-weights, "{tmp}/slip.torchscript"]
    error: ["{tmp}/slip.torchscript", "slip model not found"]
  - id: simulate-pickle-runs-command
    input: --grasp-weights whose unpickling would run `touch PWNED`
    make: [{fixture: malicious_pickle, path: best.pt}]
    argv: [simulate, --cycles, "2", --grasp-weights, "{case}/best.pt"]
    error: ["{case}/best.pt", "refused: this file needs unsafe unpickling"]
  - id: ckpt-without-config
    input: checkpoint (real weights, the run's config removed)
    make: [grasp_base, {fixture: checkpoint, path: w.pt, weights: model, drop: [config]}]
    argv: [eval, grasp, --weights, "{case}/w.pt", --data, "{case}"]
    error: ["{case}/w.pt", "checkpoint lacks 'config.train.imgsz'"]
  - id: simulate-ckpt-without-config
    input: --grasp-weights checkpoint (real weights, the run's config removed)
    make: [{fixture: checkpoint, path: w.pt, weights: model, drop: [config]}]
    argv: [simulate, --cycles, "2", --grasp-weights, "{case}/w.pt"]
    error: ["{case}/w.pt", "checkpoint lacks 'config.train.imgsz'"]
  - id: simulate-slip-ckpt-without-standardisation
    input: --slip-weights checkpoint without the feature mean/std
    make: [{fixture: checkpoint, path: w.pt, task: slip, model: slip_lstm, num_classes: null, weights: model}]
    argv: [simulate, --cycles, "2", --slip-weights, "{case}/w.pt"]
    error: ["{case}/w.pt", "checkpoint lacks 'extra.mean'"]

  # -- COCO import (`data coco`): every input checked before anything is written (issue 14) -------
  - id: coco-import-not-json
    input: COCO annotations (data coco)
    make: [labelme_image]
    argv: [data, coco, "{case}/ann.json", --images, "{case}", --out, "{tmp}/out"]
    error: ["{case}/ann.json:2:", "not valid JSON"]
    subprocess: true
  - id: coco-import-category-not-in-classes
    input: COCO annotations (data coco --classes)
    make: [labelme_image]
    argv: [data, coco, "{case}/ann.json", --images, "{case}", --out, "{tmp}/out", --classes, "fruit=strawberry"]
    error: ["{case}/ann.json", "annotations entry 1 (id 2): category 'leaf' is not in --classes"]
  - id: coco-import-rle-size-differs
    input: COCO annotations (an RLE of another size than its image)
    make: [labelme_image]
    argv: [data, coco, "{case}/ann.json", --images, "{case}", --out, "{tmp}/out"]
    error: ["{case}/ann.json", "annotations entry 0 (id 7): RLE size [32, 32] differs from its image's [64, 64]"]
  - id: coco-import-rle-bomb
    input: COCO annotations (an RLE claiming 100000x100000 pixels)
    make: [labelme_image]
    argv: [data, coco, "{case}/ann.json", --images, "{case}", --out, "{tmp}/out"]
    error: ["{case}/ann.json", "RLE size [100000, 100000] differs"]
  - id: coco-import-image-size-differs
    input: COCO annotations (width/height disagree with the image file)
    make: [labelme_image]
    argv: [data, coco, "{case}/ann.json", --images, "{case}", --out, "{tmp}/out"]
    error: ["{case}/ann.json", "images entry 0 (id 1): width x height 640x480 disagree with the image"]
  - id: coco-import-file-name-escapes
    input: COCO annotations (file_name climbs out of --images)
    make: [labelme_image]
    argv: [data, coco, "{case}/ann.json", --images, "{case}", --out, "{tmp}/out"]
    error: ["{case}/ann.json", "points outside --images"]
  - id: coco-import-ripeness-map-missing-category
    input: COCO annotations (data coco --ripeness-map)
    make: [labelme_image]
    argv: [data, coco, "{case}/ann.json", --images, "{case}", --out, "{tmp}/out", --ripeness-map, "fruit=1.0"]
    error: ["{case}/ann.json", "annotations entry 0 (id 3): category 'leaf'", "not in --ripeness-map"]

  # -- instance-ID PNGs (`data masks`) ---------------------------------------------------------------
  - id: masks-png-size-differs
    input: instance-ID PNG of another size than its image
    make: [{fixture: labelme_image, path: img/a.png}, {fixture: instance_png, path: label/a.png, width: 32, height: 48}]
    argv: [data, masks, "{case}/img", "{case}/label", --out, "{tmp}/out"]
    error: ["{case}/label/a.png", "label PNG is 32x48 but its image", "64x64"]
    subprocess: true
  - id: masks-png-missing
    input: an image without its instance-ID PNG
    make: [{fixture: labelme_image, path: img/a.png}, {fixture: labelme_image, path: img/b.png}, {fixture: instance_png, path: label/a.png}]
    argv: [data, masks, "{case}/img", "{case}/label", --out, "{tmp}/out"]
    error: ["{case}/label/b.png", "label PNG not found"]
  - id: masks-id-not-in-class-map
    input: instance-ID PNG (an id no --class-map range covers)
    make: [{fixture: labelme_image, path: img/a.png}, {fixture: instance_png, path: label/a.png, instance_id: 5}]
    argv: [data, masks, "{case}/img", "{case}/label", --out, "{tmp}/out", --class-map, "100-199=hand"]
    error: ["{case}/label/a.png", "instance id 5 is not covered by --class-map"]
  - id: masks-png-is-text
    input: instance-ID PNG that is not an image
    make: [{fixture: labelme_image, path: img/a.png}, {fixture: text_file, path: label/a.png}]
    argv: [data, masks, "{case}/img", "{case}/label", --out, "{tmp}/out"]
    error: ["{case}/label/a.png", "cannot decode this instance-ID PNG"]

  # -- model files that run code when loaded: refused without --trust-code (issue 21) ----------------
  - id: trust-torchscript-setstate-payload
    input: TorchScript file whose __setstate__ creates tmp/PWNED when torch.jit.load runs it
    make: [{fixture: torchscript_payload, path: grasp.torchscript}]
    argv: [simulate, --cycles, "1", --grasp-weights, "{case}/grasp.torchscript"]
    error: ["{case}/grasp.torchscript", "refused: this is a TorchScript file", "runs when it is loaded", "--trust-code"]
    subprocess: true
  - id: trust-torchscript-named-pt
    input: the same TorchScript payload named slip.pt (the kind comes from the bytes, not the suffix)
    make: [{fixture: torchscript_payload, path: slip.pt}]
    argv: [reproduce, success-rate, --trials, "1", --slip-weights, "{case}/slip.pt"]
    error: ["{case}/slip.pt", "refused: this is a TorchScript file", "--trust-code"]
  - id: trust-torchscript-as-checkpoint
    input: the TorchScript payload given to a checkpoint-only loader (never opened, even by torch.load)
    make: [grasp_base, {fixture: torchscript_payload, path: w.pt}]
    argv: [eval, grasp, --weights, "{case}/w.pt", --data, "{case}"]
    error: ["{case}/w.pt", "TorchScript file", "not a checkpoint"]
  - id: trust-pt2-pickle-payload
    input: torch.export .pt2 archive holding a pickle that would run `touch PWNED`
    make: [{fixture: pt2_payload, path: slip.pt2}]
    argv: [simulate, --cycles, "1", --slip-weights, "{case}/slip.pt2"]
    error: ["{case}/slip.pt2", "refused: this is a torch.export .pt2 file", "--trust-code"]
  - id: trust-extract-pt2-payload
    input: extract slip-features given the .pt2 payload (refused before the frames are even listed)
    make: [{fixture: pt2_payload, path: snap.pt2}]
    argv: [extract, slip-features, --weights, "{case}/snap.pt2", --source, "{case}", --out, "{tmp}/slip.csv"]
    error: ["{case}/snap.pt2", "torch.export .pt2", "--trust-code"]
  - id: trust-aoti-without-flag
    input: AOTInductor package (native .so code) without --trust-code
    make: [{fixture: aoti_traversal, path: grasp.aoti.pt2}]
    argv: [simulate, --cycles, "1", --grasp-weights, "{case}/grasp.aoti.pt2"]
    error: ["{case}/grasp.aoti.pt2", "refused: archive entry '../../PWNED' points outside"]
  - id: trust-aoti-zip-slip-even-trusted
    input: AOTInductor package with a ../../ entry, with --trust-code (extracting would write outside)
    make: [{fixture: aoti_traversal, path: grasp.aoti.pt2}]
    argv: [simulate, --cycles, "1", --grasp-weights, "{case}/grasp.aoti.pt2", --trust-code]
    error: ["{case}/grasp.aoti.pt2", "points outside the archive's folder"]
  - id: image-tiff-decompression-bomb
    input: image (a ~150-byte TIFF whose header claims 20000 x 20000)
    make: [yolo_base, {fixture: tiff_bomb, path: images/train/c.tif}]
    argv: [data, check, "{case}", --strict]
    output: ["images/train/c.tif: header claims 20000x20000 pixels", "decompression bomb"]
    error: ["1 problem"]

  # -- contents validated before use: checkpoint model_kwargs, format_version, export meta.json -----
  - id: ckpt-model-kwargs-huge-lstm
    input: checkpoint asking for a 10^9-unit LSTM (would allocate terabytes)
    make: [{fixture: checkpoint, path: w.pt, task: slip, model: slip_lstm, model_kwargs: {hidden: 1000000000, num_layers: "5"}}]
    argv: [export, slip, --weights, "{case}/w.pt", --format, exported, --out, "{tmp}/slip.pt2"]
    error: ["{case}/w.pt", "'hidden' is 1000000000, outside [1, 4096]", "'num_layers' must be an integer"]
  - id: ckpt-model-kwargs-a-list
    input: checkpoint whose model_kwargs is a list
    make: [grasp_base, {fixture: checkpoint, path: w.pt, model_kwargs: [3]}]
    argv: [eval, grasp, --weights, "{case}/w.pt", --data, "{case}"]
    error: ["{case}/w.pt", "model_kwargs must be a mapping"]
  - id: ckpt-format-version-string
    input: checkpoint whose format_version is the string "1"
    make: [grasp_base, {fixture: checkpoint, path: w.pt, format_version: "1"}]
    argv: [eval, grasp, --weights, "{case}/w.pt", --data, "{case}"]
    error: ["{case}/w.pt", "format_version must be an integer"]
  - id: meta-imgsz-not-a-number
    input: ONNX grasp export whose meta.json gives the input side as a string
    make: [{fixture: onnx_model, path: grasp.onnx, meta: '{"format": "harvest-export", "task": "grasp", "names": ["a", "b", "c"], "input": {"shape": [1, 3, "64", 64]}}'}]
    argv: [simulate, --cycles, "1", --grasp-weights, "{case}/grasp.onnx"]
    error: ["{case}/grasp.onnx", "meta.json refused", "'input.shape' must be a list of 3-4 positive integers"]
  - id: meta-imgsz-huge
    input: ONNX grasp export declaring a 1000000 x 1000000 input
    make: [{fixture: onnx_model, path: grasp.onnx, meta: '{"format": "harvest-export", "task": "grasp", "names": ["a", "b", "c"], "input": {"shape": [1, 3, 1000000, 1000000]}}'}]
    argv: [simulate, --cycles, "1", --grasp-weights, "{case}/grasp.onnx"]
    error: ["{case}/grasp.onnx", "at most 4096"]
  - id: meta-slip-window-and-std
    input: ONNX slip export with window 0, a 3-number std and a mean overflowing float
    make: [{fixture: onnx_model, path: slip.onnx, meta: '{"format": "harvest-export", "task": "slip", "names": ["n", "s", "d"], "input": {"shape": [1, 5, 7]}, "window": 0, "mean": [1e999, 0, 0, 0, 0, 0, 0], "std": [1, 1, 1]}'}]
    argv: [simulate, --cycles, "1", --slip-weights, "{case}/slip.onnx"]
    error: ["{case}/slip.onnx", "'window' must be an integer in [1, 1000]", "'mean' must be a list of 7 finite numbers", "'std' must be a list of 7"]
  - id: meta-json-integer-overflows-float
    input: ONNX slip export whose std holds a 400-digit integer
    make: [{fixture: onnx_model, path: slip.onnx, meta: '{"format": "harvest-export", "task": "slip", "names": ["n", "s", "d"], "input": {"shape": [1, 5, 7]}, "window": 5, "mean": [0, 0, 0, 0, 0, 0, 0], "std": [1000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000, 1, 1, 1, 1, 1, 1]}'}]
    argv: [simulate, --cycles, "1", --slip-weights, "{case}/slip.onnx"]
    error: ["{case}/slip.onnx", "'std' must be a list of 7 finite numbers > 0"]

  # -- one error path for every loader: damaged ONNX, external data outside its folder ---------------
  - id: onnx-garbage
    input: ONNX file of garbage bytes (starts like a protobuf)
    make: [{fixture: text_file, path: grasp.onnx, text: "\u0008\u0007garbage that is not a protobuf \u00ff\u00ff\u00ff", encoding: latin-1}]
    argv: [simulate, --cycles, "1", --grasp-weights, "{case}/grasp.onnx"]
    error: ["{case}/grasp.onnx"]
    subprocess: true
  - id: onnx-external-data-outside
    input: ONNX model whose initializer reads ../../etc/passwd as external data
    make: [{fixture: onnx_model, path: grasp.onnx, external: ../../etc/passwd, meta: '{"task": "grasp"}'}]
    argv: [simulate, --cycles, "1", --grasp-weights, "{case}/grasp.onnx"]
    error: ["{case}/grasp.onnx", "refused: tensor 'w' keeps its data in '../../etc/passwd', outside the model's folder"]

  # -- paths stay inside their folder ----------------------------------------------------------------
  - id: labelme-imagepath-escapes
    input: Labelme JSON whose imagePath climbs out of SRC_DIR (the image there exists)
    make: [{fixture: labelme_image, path: ../outside.png}]
    argv: [data, labelme, "{case}", --out, "{tmp}/out"]
    error: ["{case}/a.json", "imagePath '../outside.png' points outside", "must stay inside the input folder"]
  - id: labelme-imagepath-absolute
    input: Labelme JSON whose imagePath is absolute
    argv: [data, labelme, "{case}", --out, "{tmp}/out"]
    error: ["{case}/a.json", "imagePath '/etc/hostname' is an absolute path"]
  - id: labelme-json-link-outside
    input: a .json in SRC_DIR that is a symbolic link to a Labelme file outside it
    make: [labelme_image, {fixture: text_file, path: ../outside.json, text: '{"imagePath": "a.png", "shapes": []}'},
           {fixture: symlink, path: a.json, to: ../outside.json}]
    argv: [data, labelme, "{case}", --out, "{tmp}/out"]
    error: ["{case}/a.json", "symbolic link", "pointing outside"]
  - id: export-out-replaces-a-foreign-file
    input: export --out naming an existing file that is not an earlier export of this model
    make: [{fixture: checkpoint, path: w.pt, weights: model}, {fixture: text_file, path: keep.pt2, text: "my notes"}]
    argv: [export, grasp, --weights, "{case}/w.pt", --format, exported, --out, "{case}/keep.pt2"]
    error: ["{case}/keep.pt2", "not an earlier export of this model", "--overwrite"]
  - id: coco-import-image-link-outside
    input: an image in --images that is a symbolic link to a file outside it (data coco)
    make: [{fixture: labelme_image, path: ../outside.png}, {fixture: symlink, path: imgs/a.png, to: ../../outside.png}]
    argv: [data, coco, "{case}/ann.json", --images, "{case}/imgs", --out, "{tmp}/out"]
    error: ["{case}/ann.json", "images entry 0 (id 1): image 'a.png' is a symbolic link", "pointing outside {case}/imgs",
            "copy the file into the folder instead"]
    subprocess: true
  - id: masks-image-link-outside
    input: an image in IMG_DIR that is a symbolic link to a file outside it (data masks)
    make: [{fixture: labelme_image, path: ../outside.png}, {fixture: symlink, path: img/a.png, to: ../../outside.png},
           {fixture: instance_png, path: label/a.png}]
    argv: [data, masks, "{case}/img", "{case}/label", --out, "{tmp}/out"]
    error: ["{case}/img/a.png", "'a.png' is a symbolic link", "pointing outside {case}/img", "copy the file into the folder instead"]
  - id: masks-label-link-outside
    input: an instance-ID PNG in LABEL_DIR that is a symbolic link to a file outside it (data masks)
    make: [{fixture: labelme_image, path: img/a.png}, {fixture: instance_png, path: ../outside_label.png},
           {fixture: symlink, path: label/a.png, to: ../../outside_label.png}]
    argv: [data, masks, "{case}/img", "{case}/label", --out, "{tmp}/out"]
    error: ["{case}/label/a.png", "symbolic link", "pointing outside {case}/label"]
  - id: image-link-outside-dataset
    input: a dataset image that is a symbolic link to a file outside its split folder (data check)
    make: [{fixture: labelme_image, path: ../outside.png}, {fixture: symlink, path: images/train/c.png, to: ../../../outside.png},
           yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["images/train/c.png: 'c.png' is a symbolic link (or lies under one) pointing outside", "copy the file into the folder instead"]
    error: ["1 problem"]
  - id: label-link-outside-dataset
    input: a label file that is a symbolic link to a file outside its label folder (data check)
    make: [{fixture: text_file, path: ../outside.txt, text: "0 0.5 0.1 0.1 0.6 0.1 0.3 0.6\n"},
           {fixture: symlink, path: labels/train/a.txt, to: ../../../outside.txt}, yolo_base]
    argv: [data, check, "{case}", --strict]
    output: ["labels/train/a.txt: 'a.txt' is a symbolic link"]
    error: ["1 problem"]
  - id: grasp-image-link-outside
    input: a GraspData image that is a symbolic link to a file outside its class folder (data check)
    make: [{fixture: labelme_image, path: ../outside.png}, {fixture: symlink, path: train/0_ripe/link.png, to: ../../../outside.png},
           grasp_base]
    argv: [data, check, "{case}", --kind, grasp, --strict]
    output: ["train/0_ripe/link.png: 'link.png' is a symbolic link"]
    error: ["1 problem"]

  # -- JSON numbers past float range or of thousands of digits (json raises ValueError past 4300) ----
  - id: coco-import-int-of-5000-digits
    input: COCO annotations whose image width is an integer of 5000 digits (json.loads raises ValueError)
    make: [labelme_image, {fixture: long_line, path: ann.json, cell: 5000,
           head: '{"images": [{"id": 1, "file_name": "a.png", "height": 64, "width": ',
           tail: '}], "categories": [{"id": 1, "name": "fruit"}], "annotations": []}'}]
    argv: [data, coco, "{case}/ann.json", --images, "{case}", --out, "{tmp}/out"]
    error: ["{case}/ann.json", "an integer has more than 4300 digits"]
    subprocess: true
  - id: coco-import-float-overflow
    input: COCO annotations with a polygon coordinate 1e400 (parsed as inf)
    make: [labelme_image]
    argv: [data, coco, "{case}/ann.json", --images, "{case}", --out, "{tmp}/out"]
    error: ["{case}/ann.json", "annotations entry 0 (id 4)", "finite numbers"]
  - id: coco-import-int-beyond-float
    input: COCO annotations whose bbox holds a 400-digit integer (float() overflows)
    make: [labelme_image, {fixture: long_line, path: ann.json, cell: 400,
           head: '{"images": [{"id": 1, "file_name": "a.png", "width": 64, "height": 64}], "categories": [{"id": 1, "name": "fruit"}], "annotations": [{"id": 4, "image_id": 1, "category_id": 1, "bbox": [1, 1, ',
           tail: ', 3]}]}'}]
    argv: [data, coco, "{case}/ann.json", --images, "{case}", --out, "{tmp}/out"]
    error: ["{case}/ann.json", "annotations entry 0 (id 4): no 'segmentation' and no valid 'bbox'"]
  - id: coco-import-ripeness-beyond-float
    input: COCO annotations whose ripeness attribute is a 400-digit integer
    make: [labelme_image, {fixture: long_line, path: ann.json, cell: 400,
           head: '{"images": [{"id": 1, "file_name": "a.png", "width": 64, "height": 64}], "categories": [{"id": 1, "name": "fruit"}], "annotations": [{"id": 4, "image_id": 1, "category_id": 1, "bbox": [1, 1, 30, 30], "attributes": {"ripeness": ',
           tail: '}}]}'}]
    argv: [data, coco, "{case}/ann.json", --images, "{case}", --out, "{tmp}/out"]
    error: ["{case}/ann.json", "annotations entry 0 (id 4): ripeness attribute", "is not a number in [0, 1.1]"]
  - id: labelme-int-of-5000-digits
    input: Labelme JSON whose imageWidth is an integer of 5000 digits
    make: [labelme_image, {fixture: long_line, path: a.json, cell: 5000,
           head: '{"imagePath": "a.png", "imageHeight": 64, "shapes": [], "imageWidth": ', tail: '}'}]
    argv: [data, labelme, "{case}", --out, "{tmp}/out"]
    error: ["{case}/a.json", "not readable JSON", "an integer has more than 4300 digits"]
    subprocess: true
  - id: labelme-point-beyond-float
    input: Labelme JSON with a 400-digit integer coordinate
    make: [labelme_image, {fixture: long_line, path: a.json, cell: 400,
           head: '{"imagePath": "a.png", "imageHeight": 64, "imageWidth": 64, "shapes": [{"label": "strawberry", "shape_type": "polygon", "points": [[6, 6], [38, ',
           tail: '], [19, 38]]}]}'}]
    argv: [data, labelme, "{case}", --out, "{tmp}/out"]
    error: ["{case}/a.json", "'points' must be a list of [x, y] numbers"]
  - id: pred-json-int-of-5000-digits
    input: COCO results JSON with a 5000-digit score (eval detections)
    make: [yolo_base, {fixture: long_line, path: pred.json, cell: 5000,
           head: '[{"image_id": "b", "category_id": 0, "bbox": [1, 1, 5, 5], "score": ', tail: '}]'}]
    argv: [eval, detections, "{case}/pred.json", --data, "{case}"]
    error: ["{case}/pred.json", "an integer has more than 4300 digits"]
