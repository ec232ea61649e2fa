# Four objects of explore_four's kinds, drawn from ranges per seed, cleared into the bin:
# the bin's six slots (two rows of three) take them all standing apart.
name: four_objects
task: clear_table
seed: 300                   # episode k of a trial set uses seed + k
description: >-
  Find a can, a box, a bottle and a carton of sizes drawn per seed by touch alone, grasp
  each and put it in the bin, with and without haptic feedback.
world:
  # The carton's half-diagonal (7.1 cm) stays on the 0.9 m wide table.
  region: {x: [0.45, 0.98], y: [-0.375, 0.375]}
  min_spacing: 0.18
  objects:
    - {name: can, shape: cylinder, radius: [0.03, 0.045], height: [0.15, 0.22], mass: [0.2, 0.35], friction: [0.8, 1.0]}
    - {name: box, shape: box, size: [[0.05, 0.08], [0.05, 0.08], [0.15, 0.22]], mass: [0.2, 0.35], friction: [0.8, 1.0]}
    - {name: bottle, shape: cylinder, radius: [0.025, 0.035], height: [0.20, 0.25], mass: [0.1, 0.2], friction: [0.8, 1.0]}
    - {name: carton, shape: box, size: [[0.04, 0.10], [0.04, 0.10], [0.10, 0.18]], mass: [0.15, 0.35], friction: [0.8, 1.0]}
budget: {robot_time_s: 900}
variants:
  haptic: {skills: {grasp: {haptic_feedback: true}}}
  blind: {skills: {grasp: {haptic_feedback: false}}}
