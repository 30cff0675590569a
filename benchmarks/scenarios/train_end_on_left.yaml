# Training data for the rack seen end-on, theta 60 to 85 deg (insertion angles;
# the transits between them pass through the rest of the half-turn).
vibration:
  random_angle_range_deg: [60.0, 85.0]
