# Clearing a table with a glass that breaks when pressed harder than 15 N (the
# judge reports it broken): the sweep must stop gently, and the grasp must hold it
# below the RG6's least force of 25 N (haptic: by the width; blind closes at 25 N+).
name: fragile
task: clear_table
seed: 21
world:
  objects:
    - {name: glass, shape: cylinder, radius: 0.03, height: 0.15, mass: 0.2, fragile: {break_force_n: 15}, color: [0.7, 0.9, 1.0, 0.6]}
    - {name: can, shape: cylinder, radius: 0.035, height: 0.20, mass: 0.3}
    - {name: box, shape: box, size: [0.06, 0.06, 0.18], mass: 0.25}
budget: {robot_time_s: 600}
variants:
  haptic: {skills: {grasp: {haptic_feedback: true}}}
  blind: {skills: {grasp: {haptic_feedback: false}}}
