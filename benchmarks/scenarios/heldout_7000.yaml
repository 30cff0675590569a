seed: 7000
frames: 40
sequences: 8
val_fraction: 1.0
