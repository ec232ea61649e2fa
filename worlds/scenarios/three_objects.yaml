# Three standing objects, with the grasp variants that trials compare.
# The issue's example also lists the pybullet duck; it stands 6.6 cm tall as
# loaded, below the pads that sweep about 9 cm above the table, so it is left out
# of the skin_check scenarios (the format still takes it:
#   - {shape: urdf, path: "pybullet_data:duck_vhacd.urdf", scale: 1.0}).
name: three_objects
task: clear_table
seed: 7                     # episode k of a trial set uses seed + k
robot:
  skin: {update_hz: 25, noise_std: 0.5, drift_per_min: 1.0}
  fingertips: {rows: 13, cols: 6}
world:
  table: {size: [1.2, 0.9], height: 0.0}
  bin: {position: [-0.1, 0.8], size: [0.4, 0.3, 0.15]}
  region: {x: [0.45, 0.98], y: [-0.38, 0.38]}  # where objects may stand (footprints stay on the table)
  min_spacing: 0.15
  objects:
    - {shape: cylinder, radius: 0.035, height: 0.20, mass: 0.3}
    - {shape: box, size: [0.06, 0.06, 0.18], mass: 0.25, yaw_deg: [-180, 180]}
    - {shape: cylinder, radius: 0.03, height: 0.25, mass: 0.1}
skills: {}                  # per-skill parameter overrides
budget: {robot_time_s: 600}
variants:                   # named overrides, compared side by side in trials
  haptic: {skills: {grasp: {haptic_feedback: true}}}
  blind: {skills: {grasp: {haptic_feedback: false}}}
