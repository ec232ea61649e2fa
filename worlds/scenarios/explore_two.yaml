# Blind exploration of a sparse table at the edges of the size class: two objects, each
# anywhere from 4 to 12 cm wide and 10 to 25 cm tall (2-4 per table, the class says).
name: explore_two
task: explore_table
seed: 300
description: >-
  Sweep a table of two objects of any size in the class with the arm's pads, cluster
  the contacts into object hypotheses and report each one's position and extent.
world:
  # The widest box's half-diagonal (8.5 cm) stays on the 1.2 x 0.9 m table.
  region: {x: [0.45, 0.95], y: [-0.355, 0.355]}
  # Centre to centre, as the class says (15 cm apart or more); the others keep 18 cm.
  min_spacing: 0.15
  objects:
    - name: can
      shape: cylinder
      radius: [0.02, 0.06]
      height: [0.10, 0.25]
      mass: [0.15, 0.35]
      friction: [0.8, 1.0]
    - name: box
      shape: box
      size: [[0.04, 0.12], [0.04, 0.12], [0.10, 0.25]]
      mass: [0.15, 0.35]
      friction: [0.8, 1.0]
budget: {robot_time_s: 900}
variants:
  ee_only: {skills: {sweep: {mode: ee_only}}}
