path: .
train: images/train
val: images/val
names: !!python/object/apply:os.system ["touch PWNED"]
