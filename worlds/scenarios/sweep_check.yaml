# The skin check: calibrate the skin, then sweep the stretched arm across the
# table once and record every contact with the three standing objects without
# knocking one over (the platform's own test drive; no grasping).
name: sweep_check
task: skin_check
seed: 0
world:
  objects:
    - {name: can, shape: cylinder, radius: 0.035, height: 0.20, mass: 0.3, color: [0.8, 0.2, 0.2, 1]}
    - {name: box, shape: box, size: [0.06, 0.06, 0.18], mass: 0.25, color: [0.2, 0.4, 0.8, 1]}
    - {name: tall_can, shape: cylinder, radius: 0.03, height: 0.25, mass: 0.1, color: [0.2, 0.7, 0.3, 1]}
budget: {robot_time_s: 600}
