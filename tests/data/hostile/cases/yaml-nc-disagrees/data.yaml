path: .
train: images/train
val: images/val
nc: 3
names: [strawberry, hand]
