"""On-disk formats (FaultData/SnapData polygons, GraspData folders, SlipData CSV), checks,
Labelme import, transforms, and ``synth/`` (the synthetic HarvestFlex data)."""
