# toast_bread ("Toast Bread" in the paper): pinch a slice of bread standing in a rack, put it in the
# toaster's slot, then press the toaster's lever down with two fingers — a long task in which the
# hand switches between distinct poses (pinch, open, press). Built in, in the task-file format
# (docs/TASKS.md); its scripted operator is lib/sim/internal/toast_bread_operator.cc.
name: toast_bread
description: put a slice of bread in the toaster and press the lever
time_limit: 40
objects:
  - name: toaster
    shape: box
    size: [0.05, 0.07, 0.006]                # the floor plate; walls and lever are parts
    xy: [[0.50, 0.55], [0.09, 0.16]]
    yaw: [-5, 5]
    joint: fixed
    rgba: [0.78, 0.78, 0.8, 1]
    specular: 0.5
    parts:
      - {name: toaster_wall_nx, shape: box, size: [0.017, 0.07, 0.019], pos: [-0.033, 0, 0.025], rgba: [0.78, 0.78, 0.8, 1]}
      - {name: toaster_wall_px, shape: box, size: [0.017, 0.07, 0.019], pos: [0.033, 0, 0.025], rgba: [0.78, 0.78, 0.8, 1]}
      - {name: toaster_wall_ny, shape: box, size: [0.016, 0.01, 0.019], pos: [0, -0.06, 0.025], rgba: [0.78, 0.78, 0.8, 1]}
      - {name: toaster_wall_py, shape: box, size: [0.016, 0.01, 0.019], pos: [0, 0.06, 0.025], rgba: [0.78, 0.78, 0.8, 1]}
      - name: lever
        shape: box
        size: [0.013, 0.014, 0.005]
        pos: [-0.064, 0.035, 0.034]
        joint: {type: slide, name: lever_slide, axis: [0, 0, 1], range: [-0.03, 0], stiffness: 40, springref: 0.03, damping: 0.6}
        mass: 0.02
        rgba: [0.15, 0.15, 0.15, 1]
  - name: rack
    shape: box
    size: [0.03, 0.05, 0.003]
    xy: [[0.44, 0.50], [-0.17, -0.07]]
    yaw: [-6, 6]
    joint: fixed
    rgba: [0.55, 0.4, 0.25, 1]
    parts:
      - {name: rack_wall_nx, shape: box, size: [0.004, 0.045, 0.008], pos: [-0.016, 0, 0.011], rgba: [0.55, 0.4, 0.25, 1]}
      - {name: rack_wall_px, shape: box, size: [0.004, 0.045, 0.008], pos: [0.016, 0, 0.011], rgba: [0.55, 0.4, 0.25, 1]}
  - name: slice
    shape: box
    size: [0.008, [0.032, 0.036], 0.035]     # thin across x, standing in the rack
    relative_to: rack
    xy: [[-0.002, 0.002], [-0.003, 0.003]]
    z: 0.0425
    mass: 0.03
    friction: [1.0, 0.02, 0.004]
    condim: 6
    rgba: [0.9, 0.75, 0.45, 1]
    specular: 0.05
phases:
  - name: grasp                              # the slice held, out of the rack
    all:
      - contact: {object: slice, min: 2}
      - lifted: {object: slice, height: 0.03}
  # In the slot, let go of: its centre within 24 mm of the slot's midline — standing, or leaning on
  # the rim with its lower edge inside (a slice lying across the walls has its centre 33 mm out).
  - name: insert
    all:
      - inside: {object: slice, of: toaster, center: [0, 0, 0.042], half_size: [0.024, 0.05, 0.022]}
      - contact: {object: slice, max: 0}
      - at_rest: {object: slice}
  - name: press                              # the lever pushed most of its travel down
    all:
      - joint: {name: lever_slide, below: -0.018}
operator: {script: toast_bread, slice: slice, toaster: toaster, lever: lever}
