path: .
train: images/train
val: images/val
names:
  0: building
  1: trunk
