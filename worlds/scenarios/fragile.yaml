# A sweep among objects one of which breaks when pressed harder than 15 N: the
# judge reports it broken, so the sweep must stop gently.
name: fragile
task: skin_check
seed: 21
world:
  objects:
    - {name: glass, shape: cylinder, radius: 0.03, height: 0.15, mass: 0.2, fragile: {break_force_n: 15}, color: [0.7, 0.9, 1.0, 0.6]}
    - {name: can, shape: cylinder, radius: 0.035, height: 0.20, mass: 0.3}
    - {name: box, shape: box, size: [0.06, 0.06, 0.18], mass: 0.25}
budget: {robot_time_s: 600}
