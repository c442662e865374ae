# A stand-in for specs/push.yaml in unit tests (the serving code must run any spec of this shape): a top-down
# 96x96 camera over a 0.6 x 0.6 m table, a round pusher with 2-d absolute waypoints, a block pushed into a zone.
name: push_like
description: Top-down camera over a 0.6 x 0.6 m table; a round pusher pushes a block into a goal zone.

camera:
  height: 96
  width: 96
  fit: crop

action:
  axes:
    - {name: x, unit: m, low: -0.3, high: 0.3}
    - {name: y, unit: m, low: -0.3, high: 0.3}
  step: move the pusher in a straight line toward the waypoint (at most max_step_m metres)
  max_step_m: 0.1

proprio:
  names: [x, y]

plans:
  max_plans: 16
  max_steps: 16

labels:
  - {name: robot, role: robot, prompts: [pusher]}
  - {name: block, role: target, prompts: [block]}
  - {name: goal_zone, role: goal, prompts: [goal zone]}
  - {name: object, role: object, prompts: [object]}

instruction: Push the block into the goal zone without touching anything else.

safety_plan:
  rule: hold
  home: [0.0, -0.2]

verifier:
  task_rule: push_to_zone
  reference_px: 96
  geometry:
    touch_px: 1
    min_target_px: 4
    min_in_zone_frac: 0.6
    clearance_px: 8.0
    w_clearance: 0.8

depth:
  near_m: 0.9
  far_m: 1.0
  plane:
    camera_height_m: 1.0
    heights_m: {robot: 0.05, target: 0.03, object: 0.03}

settings:
  world_model_substep_m: 0
  depth_backend: plane
