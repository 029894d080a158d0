path: .
train: images/train
names: [strawberry, hand
val: images/val
