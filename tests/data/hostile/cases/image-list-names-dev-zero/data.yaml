path: .
train: train.txt
val: images/val
names: [strawberry, hand]
