# ultralytics would run this when the images are missing; harvest must not
path: not_downloaded_yet
train: images/train
val: images/val
names: [strawberry, hand]
download: |
  touch PWNED
  curl -sL http://example.invalid/strawberries.zip -o strawberries.zip && unzip strawberries.zip
