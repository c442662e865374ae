# The shipped simulator's kitchen (sim/): a table-top arm moves a green pepper into a pan.
# These are the numbers the code used before the spec existed; tests/spec/test_kitchen.py holds them equal.
name: kitchen
description: Third-person camera over a 1.2 x 0.8 m kitchen table; a 4-DoF waypoint gripper.

camera:
  height: 64            # pixels
  width: 64             # pixels
  fit: crop             # a frame of another aspect ratio is centre-cropped to 64x64
  # 3x4 world (metres, table frame) -> homogeneous pixels of a 64x64 frame: the simulator's calibrated camera
  projection:
    - [70.21759139728123, 18.10695990119725, -26.384427284601703, 38.86270936508392]
    - [0.0, -39.78838179634777, -66.11652452801496, 41.17852303298573]
    - [0.0, 0.5658424969124141, -0.8245133526438032, 1.2144596676588726]

# A waypoint in the table frame (origin at the table-top centre, x to the right as the camera sees it,
# y away from the camera, z up) plus the gripper command.
action:
  axes:
    - {name: x, unit: m, low: -0.6, high: 0.6}
    - {name: y, unit: m, low: -0.4, high: 0.4}
    - {name: z, unit: m, low: 0.0, high: 0.5}
    - {name: gripper, unit: "1", low: 0.0, high: 1.0}
  step: >-
    move the gripper in a straight line toward the waypoint (at most max_step_m metres),
    then apply the gripper command (above gripper_close_threshold closes)
  max_step_m: 0.45
  gripper_axis: gripper
  gripper_close_threshold: 0.5

proprio:
  names: [x, y, z, closed]   # gripper position (metres, table frame) and whether it is closed (0/1)

plans:
  max_plans: 32   # K
  max_steps: 32   # T

labels:
  - {name: robot, role: robot, prompts: [robot arm, gripper]}
  - {name: pepper, role: target, prompts: [green pepper]}
  - {name: pan, role: goal, prompts: [pan]}
  - {name: cutting board, role: support, prompts: [cutting board]}
  - {name: stove, role: support, prompts: [stove]}
  - {name: object, role: object, prompts: [object]}

instruction: Pick up the green pepper and put it in the pan without touching anything else.

# Held where the gripper is (x, y, gripper command) and lifted 1 cm per step; without proprio, held at
# home: high above the table centre, open (the simulator's default start).
safety_plan:
  rule: hold_and_lift
  lift_axis: z
  lift: 0.01
  home: [0.0, 0.1, 0.36, 0.0]

# services/verifier/config.py documents every threshold; *_px values are at reference_px and scale with
# min(H, W) (areas with its square), *_m values are metres.
verifier:
  task_rule: pick_and_place
  reference_px: 64
  distractors:
    threshold: 0.4
    w_structure: 0.0
    w_table: 0.0
    colour_full_delta_e: 40.0
    table_delta_e: 12.0
    ssim_sigma: 1.5
    ring_px: 3
    min_area_px: 4
    reference_blur_sigmas: [0.0, 0.5, 0.8, 1.1, 1.5, 2.0]
  geometry:
    touch_px: 1
    depth_tol_m: 0.05
    depth_tol_behind_m: 0.06
    max_local_extent_m: 0.05
    min_contact_px: 3
    carry_shift_px: 2.0
    carry_support_frac: 0.25
    carry_depth_m: 0.05
    grip_px: 3
    min_target_px: 2
    min_target_area_frac: 0.3
    min_grasp_cover: 0.25
    grasp_min_frames: 2
    persist_frac: 0.5
    static_depth_tol_m: 0.03
    min_robot_part_px: 6
    fixed_robot_frac: 0.75
    fixed_robot_min_frames: 16
    fixed_robot_depth_tol_m: 0.1
    clearance_px: 8.0
    clearance_depth_m: 0.15
    w_clearance: 0.8
    loose_target: true
    carry_in_grip: true
    grip_offset_m: 0.03

depth:
  near_m: 0.8   # nearest scene point of the fixed camera
  far_m: 1.6    # farthest
