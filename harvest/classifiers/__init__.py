"""The grasp (MobileNetV3-Small) and slip (LSTM) classifiers, their training and evaluation."""
