# The default scenario: `python main.py run` with no argument runs this one.
# Three standing objects on the table, found by touch, grasped with haptic
# feedback and put in the bin; their positions and the box's yaw are drawn from
# the seed. `--variant blind` grasps without haptic feedback.
name: default
task: clear_table
seed: 0
description: >-
  Calibrate the skin, sweep the table with the whole arm, localize what it felt,
  then grasp every object and put it in the bin, by touch alone.
world:
  region: {x: [0.45, 0.98], y: [-0.38, 0.38]}  # footprints stay on the table
  min_spacing: 0.15
  objects:
    - {name: can, shape: cylinder, radius: 0.035, height: 0.20, mass: 0.3, color: [0.8, 0.2, 0.2, 1]}
    - {name: box, shape: box, size: [0.06, 0.06, 0.18], mass: 0.25, yaw_deg: [-180, 180], color: [0.2, 0.4, 0.8, 1]}
    - {name: tall_can, shape: cylinder, radius: 0.03, height: 0.25, mass: 0.1, color: [0.2, 0.7, 0.3, 1]}
budget: {robot_time_s: 600}
variants:
  haptic: {skills: {grasp: {haptic_feedback: true}}}
  blind: {skills: {grasp: {haptic_feedback: false}}}
