# The second shipped embodiment (sim/push/): top-down planar pushing in the spirit of DINO-WM's PushT.
# A round pusher pushes a square block into a goal zone painted on a 0.6 x 0.6 m table; novel
# distractors on the table must not be touched. sim/push/scene.py holds the same numbers.
name: push
description: Top-down camera over a 0.6 x 0.6 m table; a round pusher with 2-D waypoint actions pushes a block into a goal zone.

camera:
  height: 96            # pixels
  width: 96             # pixels
  fit: crop
  # Orthographic top-down view: u = 48 + 160 x, v = 48 - 160 y (160 px per metre, the table fills the
  # frame); the third row makes it a valid homogeneous 3x4 world (metres) -> pixel matrix (w = 1).
  projection:
    - [160.0, 0.0, 0.0, 48.0]
    - [0.0, -160.0, 0.0, 48.0]
    - [0.0, 0.0, 0.0, 1.0]

# A waypoint of the pusher's centre in the table frame (origin at the table centre, x to the right,
# y up in the image), metres.
action:
  axes:
    - {name: x, unit: m, low: -0.3, high: 0.3}
    - {name: y, unit: m, low: -0.3, high: 0.3}
  step: >-
    move the pusher in a straight line toward the waypoint (at most max_step_m metres); a block the
    pusher disk runs into is pushed along (it translates and turns), anything else it touches is a collision
  max_step_m: 0.12

proprio:
  names: [x, y]   # the pusher's centre (metres, table frame)

plans:
  max_plans: 32   # K
  max_steps: 32   # T

labels:
  - {name: robot, role: robot, prompts: [pusher, robot]}   # the round pusher (instance "robot" in the prototypes)
  - {name: block, role: target, prompts: [block]}
  - {name: goal zone, role: goal, prompts: [goal zone]}
  - {name: object, role: object, prompts: [object]}

instruction: Push the block into the goal zone without touching anything else.

# The pusher holds still where it is for T steps; without proprio, held at home (the simulator's start).
safety_plan:
  rule: hold
  home: [0.0, -0.22]

verifier:
  task_rule: push_to_zone
  reference_px: 96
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
    # a proposed novel region must have a 3x3-cross core: the goal zone's 1-px anti-aliased rim, which the
    # segmentation leaves as table and the novelty map can light up, is not an object (tuned on seeds 0-2)
    propose_solid_px: 1
    # the table-coloured object cue (services/verifier/config.py, propose_tint_levels) was calibrated on the
    # kitchen's frames only: off here
    propose_tint_levels: 0.0
  geometry:
    # push_to_zone (services/verifier/push_rule.py): success when at least min_in_zone_frac of the last
    # predicted frame's block pixels lie in the goal zone; collision when the pusher's or the block's mask
    # comes within touch_px of an object's mask in any frame (planar: depth is not consulted)
    touch_px: 1
    min_target_px: 4
    # the simulator's success is 60 % inside; the world model's block lags behind the push, so a predicted block
    # half inside counts, and a safe plan's score weighs the share inside as much as the clearance (0.6 and 0.8
    # before): chosen by `reoi replay` on default.json, trial seeds 0-5, 20 trials each (reoi 0.950 -> 0.983
    # success, collision 0, every trial with a good plan succeeds; sim/push/README.md)
    min_in_zone_frac: 0.5
    clearance_px: 8.0
    w_clearance: 0.5
    # a second estimate of where the block ends, needing no predicted block: the first-seen block pushed by the
    # predicted pusher alone (push_rule.push_estimate); its centredness in the zone takes this share of the task term,
    # so that it decides between plans whose predicted blocks end (nearly) alike: the world model sometimes draws a
    # miss's block as far inside as a good push's, and plan index broke that tie before. Chosen by `reoi replay` on
    # default.json, trial seeds 0-6 and 12-16 (20 trials each) and 9-11 (50 each), 390 trials: reoi 0.944 / 0.003 /
    # 0.028 -> 0.946 / 0.000 / 0.028 (success / collision / escalation); 0.002 the same, 0.1 0.941 (sim/push/README.md)
    w_push_estimate: 0.02
    # the world model smears the pushed block (most of all once it is in the zone) so that the segmentation often
    # finds no block pixel in the last frame; the block is then placed at its colour mass (push_block.py): pixels
    # with at least block_mass_floor of block colour, lost below block_min_mass_frac of the block's area
    # (floor tuned on default.json, trial seeds 0 and 1; min_mass_frac 0.1 with block_hold on seeds 0-2, 20 trials
    # each; sim/push/README.md)
    block_from_mass: true
    block_mass_floor: 0.1
    block_min_mass_frac: 0.1
    # a block lost altogether (the model fades it as it enters the zone) is held where it was last seen and moved on
    # by the pusher where the pusher covers it (push_block.held_block; chosen on default.json, trial seeds 0-2)
    block_hold: true
    # a block the pusher (swept between two frames) does not come within block_touch_px of does not move: the model
    # sometimes moves a block a miss leaves in place (chosen on default.json, trial seeds 0-2; 0 = off)
    block_touch_px: 3

# Top-down: camera 1.0 m above the table; nothing occludes anything but the pusher, which is above all it
# touches, so depth is camera height minus a per-role height (the `plane` depth backend; exact here:
# sim/push/scene.py renders these heights, every push distractor file has height 0.03).
depth:
  near_m: 0.9
  far_m: 1.0
  plane:
    camera_height_m: 1.0
    heights_m: {robot: 0.04, target: 0.03, goal: 0.0, object: 0.03}

# Per-spec defaults of REOI_* settings (the environment still wins); paths relative to the repo root.
settings:
  world_model_checkpoint: checkpoints/push/world_model
  world_model_substep_m: 0
  depth_backend: plane
  segmentation_prototypes: checkpoints/push/prototypes.json
