"""Every threshold of the verifier, in one place, each with what it means and where it came from.

`DistractorConfig` drives persistence-based novel-distractor identification (`POST /v1/distractors`);
`GeometryConfig` drives the geometric plan verifier (`POST /v1/verify`). Both are frozen dataclasses
whose `__post_init__` refuses inconsistent values, so a bad override fails at start-up, not mid-request.
Calibration notes: `services/verifier/README.md` (numbers from `python -m services.verifier.evaluate_distractors`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

# Labels of instances that may be novel distractors. robot/target/goal/support are never candidates:
# the paper's prompt hints "only detect patches whose objects are on the white table", and in our
# label set `object` is exactly "anything else on the table" (shared.constants.LABELS).
CANDIDATE_LABELS = ("object",)

# Labels whose instances in a predicted frame the robot must not touch (reinserted distractors arrive
# separately as static layers). support (board, stove) and goal (pan) are part of the task: the
# carried pepper is meant to enter the pan above the stove.
COLLIDER_LABELS = ("object",)


@dataclass(frozen=True)
class DistractorConfig:
    """Region persistence between frame 0 and frame k of the safety-check rollout.

    Frame 0 is first blurred as much as the world model blurred the scene (the sigma of
    reference_blur_sigmas that best matches frame k on pixels expected to persist), so softness alone
    is no change. Three cues per candidate region R (the instance's mask on frame 0), each in 0..1:
      structure = 1 - mean SSIM over R (grey-level SSIM map of the full frames, Gaussian window)
      colour    = min(1, mean per-pixel CIE76 delta-E over R / colour_full_delta_e)
      tableness = fraction of R that looked unlike the table at frame 0 but looks like it at frame k
                  ("looks like table": delta-E to the local table colour < table_delta_e)
    score = max(w_table * tableness, w_structure * structure + (1 - w_structure) * colour), flagged if
    >= threshold. Calibrated on the world-model checkpoint's safety-check rollouts (30 sim scenes,
    evaluate_distractors): only the colour cue separates the spoon (thin, near-table colour, blurred by
    the world model: SSIM and tableness drop for it too) from novel distractors, so the weights of
    the other two are 0 and the threshold 0.40 means a mean dE of 16 (spoons <= 12.4, distractors
    mostly >= 14). SSIM and tableness stay in every reason.
    """

    threshold: float = 0.40
    w_structure: float = 0.0
    w_table: float = 0.0
    colour_full_delta_e: float = 40.0  # mean delta-E that counts as "colour completely lost"
    table_delta_e: float = 12.0  # a pixel within this delta-E of the local table colour looks like table
    ssim_sigma: float = 1.5  # Gaussian SSIM window (Wang et al. 2004), as skimage's gaussian_weights
    ring_px: int = 3  # width of the ring around R whose background pixels give the local table colour
    min_area_px: int = 4  # smaller regions are too small to judge: reported, never flagged
    reference_blur_sigmas: tuple[float, ...] = (0.0, 0.5, 0.8, 1.1, 1.5, 2.0)  # px, Gaussian
    # Patch novelty (DistractorRequest.novelty: the world model's kNN distance of frame0's encoder patches to its
    # clean-scene bank, / the bank's threshold). The map is upsampled to H,W (bilinear); a region's novelty is the
    # novelty_quantile of it over the region; novelty alone flags a region at novelty_ratio or more:
    # score = max(persistence score, threshold * region novelty / novelty_ratio). Calibrated on generator seeds < 1000.
    novelty_ratio: float = 1.0
    novelty_quantile: float = 0.9
    # Novel regions the segmentation gave no instance (a striped or known-coloured distractor read as background):
    # background pixels on the table (hull of the bright background of one chroma, L* >= table_min_l) under
    # novelty >= propose_ratio, unlike the table at any shade (chroma distance > propose_delta_e or L* < dark_l), in
    # 8-connected pieces of propose_min_px or more, become new flagged `object` regions.
    propose_ratio: float = 0.5
    propose_delta_e: float = 5.0   # 6 -> 5 after the segmentation's split of object-labelled parts: generator seeds
    # 700-729 at bench seeds 11-13 (3133 + 1915 distractors) +24 boxes found, -12 false; clean scenes with a flag 19 -> 19
    propose_min_px: int = 6
    # a proposed piece grows over the 8-connected background under novelty >= propose_grow_ratio that is unlike the
    # table and, off the table's hull, unlike the familiar background there (wall, floor): a tall object at the table's
    # far edge rises above the hull in the image (persistence.grow_off_table; 0: off). Issue 14, calibrated on
    # generator seeds 736-745 and 800-999 at bench seeds 11-13, clean scenes, shipped files at 14 (verifier README)
    propose_grow_ratio: float = 0.5
    table_min_l: float = 45.0
    dark_l: float = 40.0
    # a detached piece of a known instance (robot, target, goal, support) on the table with median novelty >= this is
    # a known-coloured distractor the segmentation filed under that instance (persistence.detached_pieces)
    detached_ratio: float = 0.7
    support_detached_ratio: float = 0.8   # the same for a support (board, stove): their detached pieces in clean scenes
    # (a burner, the board's rim) reach median novelty 0.7-0.8; calibrated on generator seeds 0-31 and 200 clean scenes
    main_piece_labels: tuple[str, ...] = ("target", "support")   # labels whose largest piece may be the novel one too
    # (a green box bigger than the pepper; a burner-black object on the table bigger than the stove's visible part)
    split_labels: tuple[str, ...] = ("robot",)   # instances whose novel pixels on the table are split off (split_pieces)
    split_ratio: float = 0.9   # seeds of a split piece; it grows over pixels under novelty >= split_grow_ratio
    split_grow_ratio: float = 0.8   # calibrated on generator seeds 0-15 x scene seeds 3000-3019 (0.9: as before)
    merge_px: int = 2            # proposed pieces this close to each other are one region (fragments of one object) ...
    merge_solidity_drop: float = 0.4   # ... when their union's solidity falls by at most this (1: any; generator seeds
    # 0-31 x scenes 3000-3039: 1 -> 0.4 raised box recall 0.838 -> 0.863, precision 0.843 -> 0.848)
    merge_max_piece_px: int = 25   # ... and the smaller has fewer pixels than this (0: no cap): three dark distractors
    # side by side, one filed under the robot, one under the stove, were one proposal (calibration below)
    # Flagged pieces reported as one distractor (services/verifier/grouping.py): they touch within group_gap_px and
    # their union's solidity (area / convex hull) is at most group_solidity_drop below the more convex piece's.
    # Calibrated on generator seeds 0-31 x scene seeds 3000-3039 (services/verifier/README.md); 0 px: no grouping.
    group_gap_px: int = 1
    group_solidity_drop: float = 0.15
    group_max_piece_px: int = 40   # ... and the smaller has fewer pixels (fragments' smaller piece: <= 31 px in 90 % of
    # the calibration's same-object pairs; two large solid objects side by side are two)
    # A known object class seen in several parts (the segmentation's `object`-labelled class, e.g. the spoon, one
    # instance per 8-connected part): the scene has one such object, so a part whose median novelty is >= part_ratio and
    # >= part_margin above the least novel part's is a distractor of that class's colour (persistence.class_parts).
    # The reference is the least novel part not flagged on its own cues; parts touching the robot take no part (the
    # gripper's lit piece reads as the spoon's colour and is the least novel). 0: off. Issue 14, calibrated on entries
    # of generator seeds 36-99 at bench seed 11, files 36-41 at bench seed 12, clean scenes, shipped files at 14
    # (services/verifier/README.md): spoon-coloured distractors +7 of 205 found, clean and shipped files unchanged
    part_margin: float = 0.1
    part_ratio: float = 0.7
    # a background pixel on the table whose colour no dimming of the table's can make (the best-fitting multiple of
    # the table's median RGB misses a channel by more than propose_tint_levels, in 8-bit levels) is unlike the table
    # too, where it is more than propose_tint_gap_px from every instance (anti-aliased rims mix the table with
    # them): a table-coloured object's faces are another white, its shaded sides not the table in shadow, while a
    # shadow (the gripper's) and the table's shading only dim the table's colour, every channel alike. 0: off (the
    # push spec).
    # Issue 14, calibrated on the near_table entries of generator seeds 32-99 and 700-999 at bench seeds 11 and 13,
    # clean scenes, shipped files at 14 (services/verifier/README.md)
    propose_tint_levels: float = 2.0
    propose_tint_gap_px: int = 2
    propose_tint_ratio: float = 0.4   # the novelty such a pixel needs to seed a piece (propose_ratio's role): a flat
    # table-white object's patches sit at novelty 0.42-0.51, and no clean scene of the calibration has such a piece
    propose_solid_px: int = 0    # a proposed piece that an opening with a (2r+1)-px cross erases (a 1-2 px line: the
    # anti-aliased rim between two known surfaces, e.g. the push goal zone's edge) is dropped; 0 = off (the kitchen)

    def __post_init__(self) -> None:
        if not 0.0 < self.threshold < 1.0:
            raise ValueError(f"threshold must be in (0, 1), got {self.threshold}")
        for name in ("w_structure", "w_table"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if not 0.0 <= self.novelty_quantile <= 1.0:
            raise ValueError(f"novelty_quantile must be in [0, 1], got {self.novelty_quantile}")
        for name in ("colour_full_delta_e", "table_delta_e", "ssim_sigma", "novelty_ratio", "propose_ratio",
                     "propose_delta_e", "detached_ratio", "support_detached_ratio", "split_ratio", "split_grow_ratio"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.propose_grow_ratio < 0:
            raise ValueError(f"propose_grow_ratio must be >= 0 (0: off), got {self.propose_grow_ratio}")
        if self.part_margin < 0 or self.part_ratio <= 0:
            raise ValueError(f"part_margin must be >= 0 (0: off) and part_ratio positive, got {self.part_margin}, "
                             f"{self.part_ratio}")
        if not self.reference_blur_sigmas or min(self.reference_blur_sigmas) < 0:
            raise ValueError("reference_blur_sigmas must be a non-empty tuple of sigmas >= 0")
        if self.group_gap_px < 0 or not 0.0 <= self.group_solidity_drop <= 1.0 or not 0.0 <= self.merge_solidity_drop <= 1.0:
            raise ValueError(f"group_gap_px must be >= 0, group_solidity_drop and merge_solidity_drop in [0, 1], got "
                             f"{self.group_gap_px}, {self.group_solidity_drop}, {self.merge_solidity_drop}")
        if self.ring_px < 1 or self.min_area_px < 1 or self.propose_min_px < 1 or self.group_max_piece_px < 1:
            raise ValueError("ring_px, min_area_px, propose_min_px and group_max_piece_px must be >= 1")
        if self.propose_tint_levels < 0 or self.propose_tint_gap_px < 0 or self.propose_tint_ratio < 0:
            raise ValueError("propose_tint_levels, propose_tint_gap_px and propose_tint_ratio must be >= 0 (0 levels: off)")
        if self.propose_solid_px < 0 or self.merge_max_piece_px < 0:
            raise ValueError("propose_solid_px and merge_max_piece_px must be >= 0")


@dataclass(frozen=True)
class GeometryConfig:
    """Contact and task checks on the predicted layers of each plan step.

    Depth maps are metres along the camera axis (the simulator's ground truth and the depth service's
    scale). A robot pixel is in contact with a collider when a collider pixel lies within `touch_px`
    (Chebyshev distance, so overlap counts) and the robot's depth there is inside the collider's local
    depth range widened by `depth_tol_m` in front and `depth_tol_behind_m` behind (the layer only
    shows an object's front surface; a gripper just behind it is inside the object).
    """

    touch_px: int = 1  # "touches": within this many pixels (8-neighbourhood rings)
    depth_tol_m: float = 0.05  # in front of a collider's visible surface by more than this: passes in front
    depth_tol_behind_m: float = 0.06  # behind the visible surface by less than this: inside the object
    max_local_extent_m: float = 0.05  # a collider's depth range within touch_px is capped at this depth
    min_contact_px: int = 3  # fewer contact pixels are treated as noise at a layer boundary
    carry_shift_px: float = 2.0  # target centroid moved this far from its first position -> lifted
    carry_support_frac: float = 0.25  # or: less of its ring is support (board) than this -> off the board
    carry_depth_m: float = 0.05  # held: robot and target meet within this depth (an opened gripper above is not)
    grip_px: int = 3  # robot pixels this close to a carried target move rigidly with it (the gripper)
    min_target_px: int = 2  # a smaller target mask counts as "not visible"
    min_target_area_frac: float = 0.3  # a last-frame target smaller than this share of its first-seen area is a fading
    # trace, not a placed target (world-model rollouts that hedge an early drop leave ~0.2 of it in the pan; placed
    # pepper: median 0.7-0.9, see README "Calibration")
    min_grasp_cover: float = 0.25  # the robot must touch this share of the target in a frame before carrying it
    grasp_min_frames: int = 2  # ...judged only when the carry starts at this frame index or later (0-based)
    persist_frac: float = 0.5  # an in-frame object pixel must be object in this share of the frames it is visible in
    static_depth_tol_m: float = 0.03  # ...and its depth there must stay within this of its median over the plan
    min_robot_part_px: int = 6  # robot parts apart from its largest one need this many pixels (1 = keep all)
    fixed_robot_frac: float = 0.75  # robot at a steady depth in this share of all K*T frames: a part no plan moves
    # (the base; the arm passing in front of it in one step of every plan hides it in 1/8 of the frames)
    fixed_robot_min_frames: int = 16  # fewer predicted frames in a request: no part is called fixed
    fixed_robot_depth_tol_m: float = 0.10  # a frame's robot pixel over the fixed part, farther than this in depth from
    # the part's median: the moving arm passing in front of the base, tested for contact like the rest of the arm
    clearance_px: float = 8.0  # image distance to the nearest collider that counts as full clearance
    clearance_depth_m: float = 0.15  # depth gap (when overlapping in the image) that counts as full clearance
    w_clearance: float = 0.8  # score = w * clearance + (1 - w) * how centred the target ends in the goal
    min_in_zone_frac: float = 0.6  # push_to_zone: share of the last frame's target pixels inside the goal zone that
    # counts as "pushed into the zone" (services/verifier/push_rule.py)
    block_from_mass: bool = False  # push_to_zone: where the target's mask is not whole, place the block at the
    # centroid of the frame's block-coloured mass (services/verifier/push_block.py: a world model's blurred block)
    block_mass_floor: float = 0.15  # ... a pixel counts towards that mass from this share of block colour on
    block_min_mass_frac: float = 0.4  # ... and a frame whose mass is below this share of the block's area lost it
    block_whole_frac: float = 0.8  # ... a target mask of at least this share of the block's area is used as it is
    block_hold: bool = False  # push_to_zone: a frame that lost the block gets it where it was last seen, moved on by the
    # pusher where the pusher covers it (push_block.held_block: a world model's block that fades as it is pushed)
    loose_target: bool = True  # a target carried in an earlier frame, away from its start and not held in this one (the
    # world model lost the grip between two frames, or drew the release early) is swept like a carried one from its last
    # held pose to where it is drawn, at the depth it was held at (where a dropped target lands is not its path; it is not
    # tested in that frame). Calibrated on generator seeds 400-405 and tall entries of 400-699 (services/verifier/README.md)
    carry_in_grip: bool = True  # a target away from its start (carry_shift_px) that robot pixels touch counts as carried
    # for the contact tests and sweeps whatever its drawn depth, and its pixels take the gripper's depth there (the robot's
    # median depth over the pixels touching it): the world model draws a carried pepper where it is in the image but often
    # several cm too deep, so the depth test of is_carried rejects most of its carries (the missed grasp is still judged
    # by is_carried). Calibrated on generator seeds 730-733 and tall entries of 746-999 (services/verifier/README.md)
    grip_offset_m: float = 0.03  # carry_in_grip: a held target's centre lies this much deeper than the gripper pixels
    # touching it (they are above it, nearer the camera; on the simulator's true frames the median is 2-5 cm)
    w_push_estimate: float = 0.0  # push_to_zone: a safe plan's task term is (1 - w) * the predicted block's share in the
    # zone + w * how centred the block ends when pushed by the predicted pusher alone (push_rule.push_estimate: a second
    # estimate that needs no predicted block); 0 = the predicted block alone. Scores keep 6 decimals when it is on
    block_touch_px: float = 0.0  # push_to_zone, > 0: a block stays where it was in a frame whose pusher (swept from the
    # frame before) does not come within this many px of it (push_block.untouched_stays); 0 = off

    def __post_init__(self) -> None:
        if self.touch_px < 0 or min(self.min_contact_px, self.min_target_px, self.grip_px, self.fixed_robot_min_frames,
                                    self.grasp_min_frames, self.min_robot_part_px) < 1:
            raise ValueError("touch_px must be >= 0; min_contact_px, min_target_px, grip_px, fixed_robot_min_frames, "
                             "grasp_min_frames and min_robot_part_px >= 1")
        if self.block_touch_px < 0:
            raise ValueError("block_touch_px must be >= 0")
        for name in ("depth_tol_m", "depth_tol_behind_m", "clearance_px", "clearance_depth_m", "carry_shift_px",
                     "carry_depth_m", "max_local_extent_m", "static_depth_tol_m", "fixed_robot_depth_tol_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("carry_support_frac", "w_clearance", "persist_frac", "min_target_area_frac", "fixed_robot_frac",
                     "min_grasp_cover", "min_in_zone_frac", "block_mass_floor", "block_min_mass_frac",
                     "block_whole_frac", "w_push_estimate"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")


# Fields in pixels (scaled with min(H, W) / reference_px) and in pixel counts (scaled with its square).
PX_LENGTHS = ("ring_px", "ssim_sigma", "propose_solid_px", "propose_tint_gap_px", "touch_px", "carry_shift_px", "grip_px", "clearance_px",
              "block_touch_px")
PX_AREAS = ("min_area_px", "min_contact_px", "min_target_px", "min_robot_part_px", "group_max_piece_px",
            "merge_max_piece_px")


def _scaled(cls: type, values: dict, scale: float) -> object:
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f"unknown {cls.__name__} fields {unknown}")
    out = {}
    for name, value in values.items():
        if name == "reference_blur_sigmas":
            value = tuple(float(v) * scale for v in value)
        elif name in PX_LENGTHS or name in PX_AREAS:
            factor = scale if name in PX_LENGTHS else scale * scale
            value = value * factor if isinstance(value, float) else max(1 if value else 0, round(value * factor))
        out[name] = value
    return cls(**out)


def configs_from_spec(spec) -> tuple[DistractorConfig, GeometryConfig]:
    """The verifier's thresholds from a TaskSpec (`spec.verifier`), pixel values scaled to its camera."""
    scale = min(spec.camera.height, spec.camera.width) / spec.verifier.reference_px
    return (_scaled(DistractorConfig, dict(spec.verifier.distractors), scale),
            _scaled(GeometryConfig, dict(spec.verifier.geometry), scale))
