"""SRR-Net: YOLO11-style detection, instance segmentation and ripeness regression (SPEC §2).

Modules follow the data flow: blocks → model (forward returns tensors) → assign + loss (training)
→ postprocess (decode, NMS, masks → Detections) → metrics. Import the submodules directly; this
package imports nothing so that ``harvest --help`` stays fast.
"""
