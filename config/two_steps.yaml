# Overlay for --params-file: two steps, 0 -> 50 deg at t = 0 and 50 -> 20 deg at t = 3 s.
reference:
  ros__parameters:
    step_times: [0.0, 3.0]
    steps_deg: [50.0, 20.0]
