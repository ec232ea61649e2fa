# The default scenario: `python main.py run` with no argument runs this one.
# The three objects the sweep was tuned on (STACK_NOTES.md, "Touching without
# toppling"); their positions and the box's yaw are drawn from the seed.
name: default
task: skin_check
seed: 0
description: >-
  Calibrate the skin, then sweep the stretched arm across the table and record
  every contact with the three standing objects without knocking one over.
world:
  objects:
    - {name: can, shape: cylinder, radius: 0.035, height: 0.20, mass: 0.3, color: [0.8, 0.2, 0.2, 1]}
    - {name: box, shape: box, size: [0.06, 0.06, 0.18], mass: 0.25, color: [0.2, 0.4, 0.8, 1]}
    - {name: tall_can, shape: cylinder, radius: 0.03, height: 0.25, mass: 0.1, color: [0.2, 0.7, 0.3, 1]}
budget: {robot_time_s: 600}
