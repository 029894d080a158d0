path: .
train: images/train
val: images/val
names: {0: strawberry, 2: hand}
