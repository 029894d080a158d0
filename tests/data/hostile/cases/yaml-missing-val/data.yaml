path: .
train: images/train
names: [strawberry, hand]
