# Blind exploration of a fuller table: four objects, the most the size class allows
# (2-4 per table), placed and sized by the seed as in explore.yaml.
name: explore_four
task: explore_table
seed: 200
description: >-
  Sweep a table of four objects with the arm's pads, cluster the contacts into
  object hypotheses and report each one's position and extent.
world:
  # The carton's half-diagonal (7.1 cm) stays on the 0.9 m wide table.
  region: {x: [0.45, 0.98], y: [-0.375, 0.375]}
  min_spacing: 0.18
  objects:
    - name: can
      shape: cylinder
      radius: [0.03, 0.045]
      height: [0.15, 0.22]
      mass: [0.2, 0.35]
      friction: [0.8, 1.0]
    - name: box
      shape: box
      size: [[0.05, 0.08], [0.05, 0.08], [0.15, 0.22]]
      mass: [0.2, 0.35]
      friction: [0.8, 1.0]
    - name: bottle
      shape: cylinder
      radius: [0.025, 0.035]
      height: [0.20, 0.25]
      mass: [0.1, 0.2]
      friction: [0.8, 1.0]
    - name: carton
      shape: box
      size: [[0.04, 0.10], [0.04, 0.10], [0.10, 0.18]]
      mass: [0.15, 0.35]
      friction: [0.8, 1.0]
budget: {robot_time_s: 1200}
variants:
  ee_only: {skills: {sweep: {mode: ee_only}}}
