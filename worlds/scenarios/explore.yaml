# Blind exploration of the whole table: sizes, masses and frictions vary with the
# seed, so a trial set sees a different world in every episode.
name: explore
task: explore_table
seed: 100
description: >-
  Sweep the table with the arm's pads, cluster the contacts into object
  hypotheses and report each one's position and extent.
world:
  # Every footprint stays on the 1.2 x 0.9 m table (the widest object's half-diagonal
  # is 5.7 cm): an object overhanging the edge falls at the lightest touch.
  region: {x: [0.45, 0.98], y: [-0.38, 0.38]}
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
budget: {robot_time_s: 900}
variants:
  # The paper's baseline: search with the end-effector alone (the gripper sweeps straight
  # guarded lines over the table, its wrist F/T and finger taxels the only touch sensors).
  ee_only: {skills: {sweep: {mode: ee_only}}}
