path: /nonexistent/harvest-hostile-dataset
train: images/train
val: images/val
names: [strawberry, hand]
