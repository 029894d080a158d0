path: .
train: [1, 2]
val: images/val
names: [strawberry, hand]
