# Training data for the rack seen end-on, theta -85 to -60 deg (insertion angles;
# the transits between them pass through the rest of the half-turn).
vibration:
  random_angle_range_deg: [-85.0, -60.0]
