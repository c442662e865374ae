"""Novel-distractor identification by persistence: does a region of frame 0 survive to frame k?

The paper asks a VLM which numbered patches "exist in img_init_dis but have disappeared in img_wm";
this is the same question answered with image statistics. A world model keeps in-distribution
objects (the spoon) and lets novel ones blur into the table, so a candidate region that lost its
structure (SSIM), its colour (Lab delta-E) or turned table-coloured at frame k is flagged.

Arrays: frame0, frame_k: H,W,3 uint8 RGB; id_map: H,W int32 (0 = table/background).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from skimage.color import rgb2lab
from skimage.metrics import structural_similarity

from services.verifier.config import CANDIDATE_LABELS, DistractorConfig
from services.verifier.grouping import group_pieces
from shared.contracts import DistractorScore, Instance


@dataclass(frozen=True)
class RegionCues:
    """The three 0..1 cues of one region (see DistractorConfig) and the mean SSIM behind `structure`."""

    structure: float
    colour: float
    tableness: float
    ssim: float
    delta_e: float


def blur_matched_reference(
    frame0: np.ndarray, frame_k: np.ndarray, reference: np.ndarray, cfg: DistractorConfig,
) -> tuple[np.ndarray, float]:
    """frame0 blurred as much as the world model blurred the scene, so softness alone is no change.

    reference: H,W bool, pixels expected to persist (background, support, goal, target; not the robot
    or candidates). -> (frame0 blurred by the sigma in cfg.reference_blur_sigmas with the smallest
    mean squared difference to frame_k over `reference`, that sigma)."""
    best, best_err, best_sigma = frame0, np.inf, 0.0
    if not reference.any():
        return frame0, 0.0
    target = frame_k.astype(np.float32)[reference]
    for sigma in cfg.reference_blur_sigmas:
        soft = frame0 if sigma == 0 else cv2.GaussianBlur(frame0, (0, 0), sigma)
        err = float(((soft.astype(np.float32)[reference] - target) ** 2).mean())
        if err < best_err:
            best, best_err, best_sigma = soft, err, sigma
    return best, best_sigma


def grown(mask: np.ndarray, px: int) -> np.ndarray:
    """H,W bool: `mask` and every pixel within `px` of it (chessboard distance: a (2 px + 1)-square dilation)."""
    return cv2.dilate(mask.astype(np.uint8), np.ones((2 * px + 1, 2 * px + 1), np.uint8)) > 0


def _reference_mask(id_map: np.ndarray, instances: list[Instance], cfg: DistractorConfig) -> np.ndarray:
    moving_or_judged = np.isin(id_map, [i.id for i in instances if i.label == "robot" or i.label in CANDIDATE_LABELS])
    return ~grown(moving_or_judged, cfg.ring_px)


def ssim_window(cfg: DistractorConfig) -> int:
    """Side of skimage's Gaussian SSIM window for cfg.ssim_sigma (truncate 3.5): frames need at least this."""
    return 2 * int(3.5 * cfg.ssim_sigma + 0.5) + 1


def ssim_map(frame0: np.ndarray, frame_k: np.ndarray, cfg: DistractorConfig) -> np.ndarray:
    """H,W,3 uint8 x2 -> H,W float SSIM of the grey images (Gaussian window, data range 255)."""
    g0 = cv2.cvtColor(frame0, cv2.COLOR_RGB2GRAY).astype(np.float64)
    gk = cv2.cvtColor(frame_k, cv2.COLOR_RGB2GRAY).astype(np.float64)
    _, full = structural_similarity(
        g0, gk, data_range=255.0, gaussian_weights=True, sigma=cfg.ssim_sigma, use_sample_covariance=False,
        full=True,
    )
    return full


def _table_colour(lab0: np.ndarray, id_map: np.ndarray, region: np.ndarray, ring_px: int) -> np.ndarray | None:
    """Median Lab of background pixels in a ring around `region` (the local table colour), or None."""
    ring = grown(region, ring_px) & (id_map == 0)
    if ring.sum() < 3:
        ring = id_map == 0
    if ring.sum() < 3:
        return None
    return np.median(lab0[ring], axis=0)


def region_cues(
    lab0: np.ndarray, labk: np.ndarray, ssim: np.ndarray, id_map: np.ndarray, region: np.ndarray,
    cfg: DistractorConfig,
) -> RegionCues:
    """Cues of one boolean H,W `region`, given both frames in Lab (H,W,3) and the SSIM map (H,W)."""
    mean_ssim = float(np.clip(ssim[region].mean(), -1.0, 1.0))
    delta_e = float(np.linalg.norm(lab0[region] - labk[region], axis=1).mean())
    table = _table_colour(lab0, id_map, region, cfg.ring_px)
    tableness = 0.0
    if table is not None:
        was_table = np.linalg.norm(lab0[region] - table, axis=1) < cfg.table_delta_e
        now_table = np.linalg.norm(labk[region] - table, axis=1) < cfg.table_delta_e
        tableness = float((now_table & ~was_table).sum() / max(1, (~was_table).sum()))
    return RegionCues(
        structure=float(np.clip(1.0 - mean_ssim, 0.0, 1.0)),
        colour=float(min(1.0, delta_e / cfg.colour_full_delta_e)),
        tableness=tableness, ssim=mean_ssim, delta_e=delta_e,
    )


def combine(cues: RegionCues, cfg: DistractorConfig) -> float:
    """The region's 0..1 degradation score (DistractorConfig's formula)."""
    blend = cfg.w_structure * cues.structure + (1.0 - cfg.w_structure) * cues.colour
    return float(np.clip(max(cfg.w_table * cues.tableness, blend), 0.0, 1.0))


def novelty_pixels(novelty: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """novelty: H_p,W_p float32 patch grid -> H,W float32, bilinear (patch centres at pixel-block centres)."""
    return cv2.resize(np.asarray(novelty, np.float32), (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)


def region_novelty(novelty_px: np.ndarray, region: np.ndarray, cfg: DistractorConfig) -> float:
    return float(np.quantile(novelty_px[region], cfg.novelty_quantile))


def fuse(persistence: float, novelty: float | None, cfg: DistractorConfig) -> float:
    """The region's 0..1 score: persistence, raised to threshold * novelty / novelty_ratio when that is higher."""
    if novelty is None:
        return persistence
    return float(np.clip(max(persistence, cfg.threshold * novelty / cfg.novelty_ratio), 0.0, 1.0))


def table_area(lab: np.ndarray, background: np.ndarray, cfg: DistractorConfig) -> tuple[np.ndarray, np.ndarray]:
    """-> (H,W bool: the convex hull of the table, found as the largest bright background blob of one chroma;
    (a*, b*) of the table). Shadows keep the table's chroma, the floor and wall are darker and bluer."""
    bright = background & (lab[..., 0] >= cfg.table_min_l)
    if bright.sum() < 3:
        return np.zeros(background.shape, bool), np.zeros(2)
    chroma = np.median(lab[bright][:, 1:], axis=0)
    like = bright & (np.linalg.norm(lab[..., 1:] - chroma, axis=2) < cfg.propose_delta_e)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(like.astype(np.uint8), connectivity=8)
    if count < 2:
        return np.zeros(background.shape, bool), chroma
    biggest = 1 + int(stats[1:, cv2.CC_STAT_AREA].argmax())
    hull = cv2.convexHull(np.argwhere(labels == biggest)[:, ::-1].astype(np.int32))
    area = np.zeros(background.shape, np.uint8)
    cv2.fillConvexPoly(area, hull, 1)
    return cv2.erode(area, np.ones((3, 3), np.uint8)) > 0, chroma


def propose_regions(frame0: np.ndarray, id_map: np.ndarray, novelty_px: np.ndarray, cfg: DistractorConfig,
                    instances: list[Instance] | None = None) -> list[np.ndarray]:
    """Background pixels (id 0) on the table (`table_area`) under novelty >= propose_ratio that do not look like
    the table at any shade (chroma delta-E to it > propose_delta_e, or darker than L* dark_l), in 8-connected
    pieces of propose_min_px or more, each grown off the table where it goes on unlike the familiar background there
    (`grow_off_table`, with propose_grow_ratio), and with `instances` the `detached_pieces` of known ones and the
    `split_pieces` of the robot -> their H,W
    bool masks, largest first: novel objects the segmentation gave no instance of their own."""
    background = id_map == 0
    novel = background & (novelty_px >= cfg.propose_ratio)
    lab = rgb2lab(frame0)
    table, chroma = table_area(lab, background, cfg)
    unlike = (np.linalg.norm(lab[..., 1:] - chroma, axis=2) > cfg.propose_delta_e) | (lab[..., 0] < cfg.dark_l)
    seeds = novel & table & unlike
    if cfg.propose_tint_levels:
        tint = tinted(frame0, id_map, table & background, cfg)
        unlike |= tint
        seeds |= tint & (novelty_px >= cfg.propose_tint_ratio)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(seeds.astype(np.uint8), connectivity=8)
    pieces = [labels == i for i in range(1, count) if stats[i, cv2.CC_STAT_AREA] >= cfg.propose_min_px]
    if cfg.propose_grow_ratio and pieces:
        pieces = grow_off_table(pieces, background & unlike & (novelty_px >= cfg.propose_grow_ratio)
                                & (table | unlike_off_table(lab, background & ~table, novelty_px, cfg)))
    if instances is not None:
        pieces += detached_pieces(id_map, instances, novelty_px, table, cfg)
        taken = np.zeros(id_map.shape, bool)
        for piece in pieces:
            taken |= piece
        pieces += [p & ~taken for p in split_pieces(id_map, instances, novelty_px, table, cfg) if (p & ~taken).sum() >= cfg.propose_min_px]
    if cfg.propose_solid_px:
        pieces = [p for p in pieces if solid(p, cfg.propose_solid_px)]
    return sorted(merge_touching(pieces, cfg.merge_px, cfg.merge_solidity_drop, cfg.merge_max_piece_px or None),
                  key=lambda m: -int(m.sum()))


def tinted(frame0: np.ndarray, id_map: np.ndarray, table: np.ndarray, cfg: DistractorConfig) -> np.ndarray:
    """H,W bool: `table` pixels (background on the table) whose RGB no dimming of the table's colour makes: the
    best-fitting multiple f * t of the table's median RGB t misses a channel by more than propose_tint_levels, and the
    pixel lies more than propose_tint_gap_px from every instance (an anti-aliased rim mixes the table with it). A
    shadow or the table's own shading scales every channel alike; a table-coloured object's lit or shaded faces are
    another colour of about the table's chroma."""
    if table.sum() < 3:
        return np.zeros(table.shape, bool)
    rgb = frame0.astype(np.float64)
    t = np.median(rgb[table], axis=0)
    f = (rgb @ t) / max(float(t @ t), 1e-9)
    off = np.abs(rgb - f[..., None] * t).max(axis=2) > cfg.propose_tint_levels
    if cfg.propose_tint_gap_px:
        off &= ~grown(id_map != 0, cfg.propose_tint_gap_px)
    return table & off


def unlike_off_table(lab: np.ndarray, off: np.ndarray, novelty_px: np.ndarray, cfg: DistractorConfig) -> np.ndarray:
    """H,W bool: pixels whose L*a*b* is farther than propose_delta_e from the familiar background off the table (the
    median of the background off the table under novelty < propose_ratio: the wall, the floor); all of them where
    none is familiar."""
    familiar = off & (novelty_px < cfg.propose_ratio)
    if familiar.sum() < cfg.propose_min_px:
        return np.ones(off.shape, bool)
    return np.linalg.norm(lab - np.median(lab[familiar], axis=0), axis=2) > cfg.propose_delta_e


def grow_off_table(pieces: list[np.ndarray], grow: np.ndarray) -> list[np.ndarray]:
    """Each piece grown over the 8-connected `grow` pixels (background unlike the table under novelty) that touch it,
    on the table or off it: a tall object standing near the table's far edge rises above the table's hull in the
    image, and its part beyond the hull used to be left out of the proposal (a box too small to match)."""
    count, labels = cv2.connectedComponents((grow | np.logical_or.reduce(pieces)).astype(np.uint8), connectivity=8)
    out = []
    for piece in pieces:
        grown = np.isin(labels, np.unique(labels[piece]))
        if not any((grown & p).any() for p in out):
            out.append(grown)
    return out


def solid(piece: np.ndarray, radius: int) -> bool:
    """piece: H,W bool -> whether some pixel survives an opening with a cross of that radius (a line does not)."""
    cross = cv2.getStructuringElement(cv2.MORPH_CROSS, (2 * radius + 1, 2 * radius + 1))
    return bool(cv2.morphologyEx(piece.astype(np.uint8), cv2.MORPH_OPEN, cross).any())


def merge_touching(pieces: list[np.ndarray], gap_px: int, max_drop: float = 1.0,
                   max_piece_px: int | None = None) -> list[np.ndarray]:
    """Pieces closer than gap_px to each other -> one piece (the fragments of one striped object are one object), as
    long as their union stays about as convex as its parts (solidity falling by at most max_drop,
    `grouping.group_pieces`) and, with max_piece_px, the smaller has fewer pixels than that: the background pieces
    of two objects side by side stay two."""
    if len(pieces) < 2 or gap_px < 1:
        return pieces
    out = []
    for group in group_pieces(pieces, gap_px, max_drop, max_piece_px):
        union = pieces[group[0]].copy()
        for i in group[1:]:
            union |= pieces[i]
        out.append(union)
    return out


def detached_pieces(id_map: np.ndarray, instances: list[Instance], novelty_px: np.ndarray, table: np.ndarray,
                    cfg: DistractorConfig) -> list[np.ndarray]:
    """Pieces of a known instance (robot, target, goal, support) apart from its largest one, on the table, of
    propose_min_px or more, whose median novelty is >= detached_ratio (support_detached_ratio for a support): an
    object of a known colour that the segmentation filed under the known instance (an orange box read as part of the
    arm)."""
    out = []
    for inst in instances:
        if inst.label in CANDIDATE_LABELS:
            continue
        count, labels, stats, _ = cv2.connectedComponentsWithStats((id_map == inst.id).astype(np.uint8), connectivity=8)
        if count < 3:
            continue
        main = 1 + int(stats[1:, cv2.CC_STAT_AREA].argmax())
        found = []
        for i in range(1, count):
            piece = labels == i
            if i == main and inst.label not in cfg.main_piece_labels:
                continue
            if stats[i, cv2.CC_STAT_AREA] < cfg.propose_min_px or table[piece].mean() < 0.5:
                continue
            if float(np.median(novelty_px[piece])) >= (cfg.support_detached_ratio if inst.label == "support" else cfg.detached_ratio):
                found.append(piece)
        if len(found) < count - 1:            # never the whole instance: some piece of it stays what it was
            out += found
    return out


def split_pieces(id_map: np.ndarray, instances: list[Instance], novelty_px: np.ndarray, table: np.ndarray,
                 cfg: DistractorConfig) -> list[np.ndarray]:
    """Pixels of a split_labels instance (the robot) on the table under novelty >= split_ratio (the seeds), grown
    (hysteresis) over that instance's pixels on the table under novelty >= split_grow_ratio, in 8-connected pieces
    of propose_min_px or more: an object touching the arm that the segmentation joined to it (issue 14 item 4: two
    checker crates against the robot's base; the patch map is coarse, so its novelty fades towards the crate's edge)."""
    out = []
    for inst in instances:
        if inst.label not in cfg.split_labels:
            continue
        own = (id_map == inst.id) & table
        seeds = own & (novelty_px >= cfg.split_ratio)
        grow = own & (novelty_px >= min(cfg.split_ratio, cfg.split_grow_ratio))
        count, labels, stats, _ = cv2.connectedComponentsWithStats(grow.astype(np.uint8), connectivity=8)
        for i in sorted(set(np.unique(labels[seeds]).tolist()) - {0}):
            if stats[i, cv2.CC_STAT_AREA] >= cfg.propose_min_px:
                out.append(labels == i)
    return out


def class_parts(id_map: np.ndarray, instances: list[Instance], novelty_px: np.ndarray,
                cfg: DistractorConfig) -> dict[int, tuple[float, int, float]]:
    """The parts of a known object class that are distractors of its colour: candidate instances whose name is a finer
    class than their label (the spoon; a generic `object` segment is named after its label) share that name in
    several instances (the segmentation gives a class one instance per 8-connected part), and the scene holds one
    such object. `instances`: those still in question (a part flagged on its own cues is no reference). A part whose
    median novelty is >= part_ratio and >= part_margin above the least novel part's is another object of that
    colour -> {id: (its median novelty, the least novel part's id, that part's)}. Parts within 1 px of the robot take
    no part (a lit piece of the gripper reads as the spoon's colour); the least novel part always stays; part_margin
    0: off."""
    if not cfg.part_margin:
        return {}
    robot = np.isin(id_map, [i.id for i in instances if i.label == "robot"])
    near_robot = grown(robot, 1)
    by_name: dict[str, list[tuple[float, int]]] = {}
    for inst in instances:
        if inst.label not in CANDIDATE_LABELS or inst.name == inst.label:
            continue
        region = id_map == inst.id
        if region.sum() < cfg.min_area_px or (region & near_robot).any():
            continue
        by_name.setdefault(inst.name, []).append((float(np.median(novelty_px[region])), inst.id))
    out = {}
    for parts in by_name.values():
        if len(parts) < 2:
            continue
        low, low_id = min(parts)
        for nov, i in parts:
            if i != low_id and nov >= cfg.part_ratio and nov >= low + cfg.part_margin:
                out[i] = (nov, low_id, low)
    return out


def identify_distractors(
    frame0: np.ndarray, frame_k: np.ndarray, id_map: np.ndarray, instances: list[Instance],
    cfg: DistractorConfig, k: int = 5, novelty: np.ndarray | None = None,
) -> list[DistractorScore]:
    """One DistractorScore per candidate instance (label in CANDIDATE_LABELS), in instance order.
    novelty: H_p,W_p float32 patch novelty of frame0 (> 1 novel), fused as `fuse` says; None: persistence only."""
    novelty_px = None if novelty is None else novelty_pixels(novelty, id_map.shape)
    reference, sigma = blur_matched_reference(frame0, frame_k, _reference_mask(id_map, instances, cfg), cfg)
    lab0, labk = rgb2lab(reference), rgb2lab(frame_k)
    ssim = ssim_map(reference, frame_k, cfg)
    judged = []
    for inst in instances:
        if inst.label not in CANDIDATE_LABELS:
            continue
        region = id_map == inst.id
        area = int(region.sum())
        if area < cfg.min_area_px:
            judged.append((inst, area, None, 0.0, None))
            continue
        cues = region_cues(lab0, labk, ssim, id_map, region, cfg)
        nov = None if novelty_px is None else region_novelty(novelty_px, region, cfg)
        judged.append((inst, area, cues, fuse(combine(cues, cfg), nov, cfg), nov))
    # the parts of a known class judged against its least novel part that is no distractor on its own cues
    unflagged = {inst.id for inst, _, cues, score, _ in judged if cues is not None and score < cfg.threshold}
    parts = {} if novelty_px is None else class_parts(
        id_map, [i for i in instances if i.id in unflagged or i.label not in CANDIDATE_LABELS], novelty_px, cfg)
    scores: list[DistractorScore] = []
    for inst, area, cues, score, nov in judged:
        if cues is None:
            scores.append(DistractorScore(
                id=inst.id, score=0.0, flagged=False,
                reason=f"#{inst.id} ({inst.name}): {area} px on frame 0, too small to judge",
            ))
            continue
        part = ""
        if inst.id in parts:
            part_nov, low_id, low = parts[inst.id]
            score, part = cfg.threshold, (f"; flagged as another {inst.name}: median patch novelty {part_nov:.2f}, "
                                          f"{part_nov - low:.2f} above its least novel part #{low_id} ({low:.2f})")
        flagged = score >= cfg.threshold
        verdict = "degraded" if flagged and not part else "persists"
        scores.append(DistractorScore(
            id=inst.id, score=round(score, 4), flagged=flagged,
            reason=(
                f"#{inst.id} ({inst.name}) {verdict} by frame {k}: SSIM {cues.ssim:.2f}, "
                f"colour change dE {cues.delta_e:.1f}, {cues.tableness:.0%} now looks like table"
                + ("" if nov is None else f", patch novelty {nov:.2f} (flags at {cfg.novelty_ratio:g})")
                + part + f" (score {score:.2f}, threshold {cfg.threshold:.2f}; frame 0 blurred by sigma {sigma:g} px to match)"
            ),
        ))
    return scores
