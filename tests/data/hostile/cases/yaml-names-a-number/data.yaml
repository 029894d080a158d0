path: .
train: images/train
val: images/val
names: 5
