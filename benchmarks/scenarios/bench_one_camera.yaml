# one camera for 200 s at 2 fps: the bench's single long sequence (vibrack bench)
seed: 5100
frames: 400
sequences: 1
val_fraction: 1.0
