# pick_place ("Collect Toy" in the paper): grasp a toy on the table and place it in a bin.
# The built-in task, written in the task-file format (docs/TASKS.md); compiled into dq.
name: pick_place
description: grasp a toy and place it in a bin
time_limit: 30
objects:
  - name: toy
    shape: {choose: [box, cylinder]}
    color: {choose: [red, yellow, green, orange, purple]}
    size:                                   # half extents (m); [lo, hi] is drawn per seed
      box: [[0.016, 0.021], [0.016, 0.021], [0.018, 0.026]]
      cylinder: [[0.016, 0.020], [0.018, 0.026]]   # radius, half height
    xy: [[0.42, 0.54], [-0.20, -0.02]]
    yaw: [-34.3774677078494, 34.3774677078494]   # degrees (+-0.6 rad)
    mass: 0.06
    condim: 6
    friction: [1.0, 0.02, 0.004]
    specular: 0.3
  - name: bin
    open_box: {inner_half_width: 0.075, wall_height: 0.055, thickness: 0.008}
    xy: [[0.44, 0.56], [0.16, 0.25]]
    rgba: [0.25, 0.45, 0.75, 1]
    specular: 0.2
phases:
  - name: grasp                             # held by the hand, off the table
    all:
      - contact: {object: toy, min: 2}
      - lifted: {object: toy, height: 0.03}
  - name: place                             # resting in the bin, released
    all:
      - inside: {object: toy, region: bin}
      - contact: {object: toy, max: 0}
      - at_rest: {object: toy, speed: 0.05}
operator: {script: pick_place, object: toy, container: bin}
