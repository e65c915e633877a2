"""An analytic Dex-Net-2.0-style grasp planner on the depth image (stands in for GQ-CNN, paper §V-A).

The paper uses a pretrained Dex-Net 2.0 GQ-CNN, which cannot be downloaded here. This planner keeps its
structure: sample antipodal grasp candidates on the OOI's mask, reject the infeasible ones, and score each by
robustness under perturbation.

A candidate is a grasp centre on the OOI's mask and an image-plane axis angle. Centres lie deep inside the mask,
plus, where part of the mask is too wide for the open hand, up to ``THIN_CENTRES`` on its narrower parts (a
mug's handle beside its body). Along the axis, the two contacts are where the axis leaves the OOI's mask; their
inward surface normals (the gradient of the smoothed mask, i.e. of the object's depth edges seen from above) must
lie inside the friction cone around the closing direction (antipodal). It is feasible when the object's width there
fits the open pads' 77.8 mm gap less ``FIT_MARGIN``, the pads' centre can go at least ``min_depth`` below the local top
(for a thin object: the fingertips past its mid-height) while both open fingers descend without touching anything
(their footprints on the height map stay below the fingertips), and where the hand would be lower than the bin
walls, both its ends stay inside the bin. The pads close symmetrically at that height, so the hand centres on the
part of the axis where the OOI's top reaches them when that part's middle lies more than ``MAX_OFFSET`` off the
contacts' midpoint (a box lying tilted, whose silhouette's middle is not the middle of what the pads meet), and
opens wide enough to clear both contacts from there; where the open hand cannot, the candidate is refused. Where
the OOI is hollow (a standing bowl or mug, :meth:`_Context.solid_part`), candidates are also planned on its rim, the
mask less its cavity, so that one finger goes down inside (Dex-Net samples its contacts on depth edges, which a rim
has). Like GQ-CNN, it does not check the hand's body above the fingers against the neighbours: physics decides what a
neighbour in its way does. The robust quality in [0, 1] is the
share of ``perturbations`` draws (centre, angle, friction coefficient) that stay antipodal, feasible and
collision-free; the best nominal candidates are scored this way and the most robust one is returned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from mssearch.config import GraspConfig
from mssearch.perception.masks import box_and_pixels
from mssearch.perception.scene import SceneObservation
from mssearch.sim.gripper import (
    FIT_MARGIN,
    HAND_ABOVE_TOOL,
    HAND_HALF_SPAN,
    PAD_GAP_OPEN,
    PAD_THICKNESS,
    PAD_WIDTH,
    TIP_BELOW_TOOL,
)

# Design constants of the planner (docs/decisions.md says what each replaced and what it measured).
THIN_CENTRES, THIN_SPACING = 8, 0.008  # extra centres on a mask's parts narrower than the open hand, 8 mm apart
MAX_OFFSET = 0.003  # m: the pads' slice of the OOI off the contacts' midpoint beyond which the hand re-centres
WINDOW_MARGIN = 4  # px: the gradient's window reaches this far past the blur's kernel around the mask's box
RIM_DEPTH = 0.01  # m: a cavity this deep below the OOI's rim is also grasped on the rim, one finger inside


@dataclass
class PlannedGrasp:
    """A grasp for :func:`mssearch.sim.primitives.grasp` (world frame, m, rad), its quality, and for drawing
    the contact pixels (u, v); ``tilt`` the hand's lean about and across the closing axis (rad; top-down: 0)."""

    centre: tuple[float, float, float]
    axis_angle: float
    width: float
    depth: float
    quality: float
    contacts: tuple[tuple[float, float], tuple[float, float]]
    tilt: tuple[float, float] = (0.0, 0.0)


@dataclass
class _Candidate:
    centre_uv: np.ndarray
    angle: float
    contacts: tuple[np.ndarray, np.ndarray]
    width: float
    top: float
    pad_height: float
    margin: float
    shift: float = 0.0  # the hand's centre from the contacts' midpoint, as a share of first -> second


class AntipodalGraspPlanner:
    """Plans top-down parallel-jaw grasps from a :class:`SceneObservation`; see the module docstring."""

    def __init__(self, config: GraspConfig) -> None:
        self.config = config
        self.max_width = PAD_GAP_OPEN - FIT_MARGIN

    def plan(self, scene: SceneObservation, ooi: int) -> PlannedGrasp | None:
        """The most robust grasp of object ``ooi``, or None when no candidate is feasible (quality -1).

        Candidates are planned on the OOI's mask, then, where it has a cavity (``RIM_DEPTH``), on its rim: the mask
        less the cavity, so that one finger goes down inside it (:meth:`_Context.solid_part`); the most robust of
        both wins."""
        mask = scene.masks.get(ooi)
        if mask is None or not mask.any():
            return None
        config = self.config
        rng = np.random.default_rng(config.seed)
        context = _Context(scene, mask, config)
        best, quality = self._most_robust(context, rng, None, -1.0)
        if quality < 1.0:  # nothing is more robust than 1
            rim = context.solid_part(RIM_DEPTH, PAD_WIDTH * PAD_THICKNESS)
            if rim is not None:
                best, quality = self._most_robust(_Context(scene, rim, config), rng, best, quality)
        return None if best is None else self._to_world(scene, best, quality)

    def qualities_at(
        self, scene: SceneObservation, ooi: int, grasps: list[tuple[tuple[float, float], float]]
    ) -> list[float]:
        """The planner's robust quality of each grasp of ``ooi`` given as (centre pixel (u, v), closing-axis image
        angle in rad): the share of perturbed copies that stay feasible, or -1 when the analytic checks reject the
        grasp itself (the analytic baseline of labelled candidates). The mask's context is built once."""
        mask = scene.masks.get(ooi)
        if mask is None or not mask.any():
            return [-1.0] * len(grasps)
        context = _Context(scene, mask, self.config)
        centres = np.array([centre_uv for centre_uv, _ in grasps], dtype=float).reshape(-1, 2)
        evaluated = self._evaluate_many(
            context, centres, [angle for _, angle in grasps], [self.config.friction] * len(grasps)
        )
        # Each grasp's perturbations drawn as if it were scored alone.
        return [
            -1.0 if found is None else self._robustness(context, found, np.random.default_rng(self.config.seed))
            for found in evaluated
        ]

    def refusals_at(
        self, scene: SceneObservation, ooi: int, grasps: list[tuple[tuple[float, float], float]]
    ) -> list[str]:
        """Which analytic check refuses each grasp of ``ooi`` (centre pixel (u, v), closing-axis image angle), the
        first in the order they run, or ``""`` where the grasp passes them all (at the nominal friction):

        ``off_mask`` the centre is not on the object; ``too_wide`` the object's width there exceeds the open hand
        (less ``FIT_MARGIN``); ``not_antipodal`` a contact normal lies outside the friction cone; ``off_centre``
        the part of the object the pads reach lies off their middle and the open hand cannot re-centre on it;
        ``fingers_blocked`` an open finger's footprint meets something (a neighbour, the object's own side) too
        high for the pads to go ``min_depth`` down; ``too_thin`` the floor stops them first; ``bin_wall`` the hand
        would meet a bin wall. What the physics oracle (``mssearch/eval/oracle.py``) compares with its lifts."""
        mask = scene.masks.get(ooi)
        if mask is None or not mask.any():
            return ["off_mask"] * len(grasps)
        context = _Context(scene, mask, self.config)
        centres = np.array([centre_uv for centre_uv, _ in grasps], dtype=float).reshape(-1, 2)
        reasons = [""] * len(grasps)
        self._evaluate_many(
            context, centres, [angle for _, angle in grasps], [self.config.friction] * len(grasps), reasons
        )
        return reasons

    def _most_robust(
        self, context: _Context, rng: np.random.Generator, best: _Candidate | None, best_quality: float
    ) -> tuple[_Candidate | None, float]:
        """The most robust of ``best`` and the best nominal candidates on ``context``'s outline, with its quality."""
        for candidate in self._nominal(context)[: self.config.robust_candidates]:
            quality = self._robustness(context, candidate, rng)
            if quality > best_quality:
                best, best_quality = candidate, quality
        return best, best_quality

    def _nominal(self, context: _Context) -> list[_Candidate]:
        """The feasible antipodal candidates on ``context``'s outline, widest friction margin first."""
        centres = context.centres(self.config.centres)
        centres += context.thin_centres(THIN_CENTRES, self.max_width, THIN_SPACING)
        if not centres:
            return []
        angles = [math.pi * index / self.config.angles for index in range(self.config.angles)]
        grid = np.repeat(np.array(centres), len(angles), axis=0)  # each centre at every angle, centre by centre
        evaluated = self._evaluate_many(context, grid, angles * len(centres), [self.config.friction] * len(grid))
        nominal = [candidate for candidate in evaluated if candidate is not None]
        nominal.sort(key=lambda c: -c.margin)
        return nominal

    def _robustness(self, context: _Context, candidate: _Candidate, rng: np.random.Generator) -> float:
        """The share of ``perturbations`` perturbed copies of ``candidate`` that stay feasible. The draws come in
        the order they always did (centre, angle, friction per copy); the copies are evaluated in one batch."""
        config = self.config
        pixel = context.metres_per_pixel
        centres, angles, frictions = [], [], []
        for _ in range(config.perturbations):
            centres.append(candidate.centre_uv + rng.normal(0.0, config.centre_noise / pixel, size=2))
            angles.append(candidate.angle + rng.normal(0.0, math.radians(config.angle_noise_deg)))
            frictions.append(rng.uniform(config.friction_low, config.friction))
        evaluated = self._evaluate_many(context, np.array(centres), angles, frictions)
        return sum(found is not None for found in evaluated) / config.perturbations

    def _evaluate(self, context: _Context, centre: np.ndarray, angle: float, friction: float) -> _Candidate | None:
        """The candidate at ``centre`` (u, v) and image angle ``angle`` if antipodal and feasible, else None."""
        return self._evaluate_many(context, np.asarray(centre, dtype=float)[None, :], [angle], [friction])[0]

    def _evaluate_many(
        self,
        context: _Context,
        centres: np.ndarray,
        angles: list[float],
        frictions: list[float],
        reasons: list[str] | None = None,
    ) -> list[_Candidate | None]:
        """:meth:`_evaluate` of every (centre (N, 2), angle, friction) at once, stage by stage on the candidates still
        alive: the same arithmetic, element by element, as one candidate at a time (cosines, norms and cone angles
        through ``math``; a 2-vector dot product as two products and a sum, which is what ``@`` gave on the machine
        measured), so the same candidates come out, at a fraction of the cost of a Python loop over them (numpy has
        no ragged rays; each stage pads its rays to the longest and masks the rest). ``reasons``, when given, gets
        the name of the check that refused each candidate (:meth:`refusals_at`)."""

        def refuse(indices: np.ndarray, reason: str) -> None:
            if reasons is not None:
                for index in np.asarray(indices).reshape(-1).tolist():
                    if not reasons[index]:
                        reasons[index] = reason

        config, pixel = self.config, context.metres_per_pixel
        count = len(angles)
        found: list[_Candidate | None] = [None] * count
        if count == 0:
            return found
        directions = np.array([[math.cos(angle), math.sin(angle)] for angle in angles])
        # Along each axis, the run of mask pixels through the centre: its ends are the contacts.
        reach = int(math.ceil(self.max_width / pixel)) + 2
        steps = np.arange(-reach, reach + 1)
        rays = centres[:, None, :] + steps[None, :, None] * directions[:, None, :]
        outside = ~context.mask_at(rays.reshape(-1, 2)).reshape(count, len(steps))
        behind, ahead = outside[:, reach - 1 :: -1], outside[:, reach + 1 :]
        alive = ~outside[:, reach] & behind.any(axis=1) & ahead.any(axis=1)
        refuse(np.flatnonzero(outside[:, reach]), "off_mask")
        refuse(np.flatnonzero(~alive), "too_wide")  # on the mask, but no end of it within the open hand's reach
        before = reach - 1 - np.argmax(behind, axis=1)  # the last pixel off the mask before the centre
        after = reach + 1 + np.argmax(ahead, axis=1)  # the first after it
        low, high = before - reach + 0.5, after - reach - 0.5
        width = (high - low) * pixel
        refuse(np.flatnonzero(alive & (width > self.max_width)), "too_wide")
        alive &= width <= self.max_width
        first, second = centres + low[:, None] * directions, centres + high[:, None] * directions
        # Antipodal: both inward normals (the smoothed mask's unit gradients) inside the friction cone around the
        # closing direction. Norms and cone angles through ``math`` (numpy's hypot differs in the last bit).
        alive = np.flatnonzero(alive)
        directions_alive = directions[alive]
        margins = np.full(count, -np.inf)
        dots = []
        for points, sign in ((first, 1.0), (second, -1.0)):
            gradients = context.gradients_at(points[alive])
            norms = np.array([math.hypot(gu, gv) for gu, gv in gradients.tolist()]).reshape(-1)
            normals = gradients / np.where(norms > 1e-6, norms, np.nan)[:, None]  # NaN: no normal
            dots.append(sign * (normals[:, 0] * directions_alive[:, 0] + normals[:, 1] * directions_alive[:, 1]))
        margin = np.minimum(dots[0], dots[1])
        cones = np.array([math.cos(math.atan(frictions[index])) for index in alive]).reshape(-1)
        antipodal = margin >= cones  # False where a normal is NaN
        margins[alive[antipodal]] = margin[antipodal]
        refuse(alive[~antipodal], "not_antipodal")
        alive = np.flatnonzero(margins > -np.inf)
        if alive.size == 0:
            return found
        # The hand centres on the contacts' midpoint: the fingers close symmetrically.
        directions, low, high, width = directions[alive], low[alive], high[alive], width[alive]
        middle = (first[alive] + second[alive]) / 2.0
        half_width = (high - low) / 2.0
        # The OOI's top along the axis, contact to contact, 1 px apart (offsets -half_width .. half_width).
        length = (2.0 * half_width + 1.0).astype(int)
        offsets, on_profile = _padded_runs(-half_width, length)
        points = middle[:, None, :] + offsets[:, :, None] * directions[:, None, :]
        profile = np.where(on_profile, context.heights_at(points.reshape(-1, 2)).reshape(on_profile.shape), -np.inf)
        top = profile.max(axis=1)
        opening = np.minimum(PAD_GAP_OPEN, width + 2 * config.width_margin)
        pad_height = self._pad_heights(context, middle, directions, half_width, half_width, opening, top)
        shift = np.zeros(len(alive))
        # The pads close symmetrically at pad_height, so the slice of the OOI that reaches that high must lie centred
        # between them, or the first pad to touch it pushes it over (a box lying tilted, a can on its rim). Where it
        # is not, the hand moves onto the slice's middle if it can open wide enough to clear both contacts from
        # there, and the slice must then be centred at the pads' height there; else the candidate is refused.
        offset = self._slice_offsets(profile, length, pad_height, top)
        keep = np.ones(len(alive), dtype=bool)
        moved = np.flatnonzero(np.abs(offset) * pixel > MAX_OFFSET)
        if moved.size:
            clear = half_width[moved] + np.abs(offset[moved])  # px from the slice's middle to the farther contact
            fits = 2.0 * clear * pixel <= self.max_width
            keep[moved[~fits]] = False
            moved, clear = moved[fits], clear[fits]
            shift[moved] = offset[moved]
            middle[moved] = middle[moved] + offset[moved, None] * directions[moved]
            width[moved] = 2.0 * clear * pixel
            opening[moved] = np.minimum(PAD_GAP_OPEN, width[moved] + 2 * config.width_margin)
            behind, ahead = half_width[moved] + shift[moved], half_width[moved] - shift[moved]
            pad_height[moved] = self._pad_heights(
                context, middle[moved], directions[moved], behind, ahead, opening[moved], top[moved]
            )
            again = self._slice_offsets(profile[moved], length[moved], pad_height[moved], top[moved])
            keep[moved[np.abs(again - shift[moved]) * pixel > MAX_OFFSET]] = False
        refuse(alive[~keep], "off_centre")
        # Deep enough: the pads' centre ``min_depth`` below the top, or, for an object too thin for that (the
        # pads' centre cannot go below floor + 12 mm), the fingertips past its mid-height, where its silhouette
        # (the contacts above) is widest.
        tips_below_top = top - (pad_height - TIP_BELOW_TOOL)
        floor = context.scene.floor_height
        shallow = keep & (top - pad_height < config.min_depth) & (tips_below_top < (top - floor) / 2.0)
        floor_bound = pad_height <= floor + 0.012 + 1e-9  # the floor, not a footprint, set the pads' height
        refuse(alive[shallow & floor_bound], "too_thin")
        refuse(alive[shallow & ~floor_bound & (pad_height > top - config.max_depth + 1e-9)], "fingers_blocked")
        refuse(alive[shallow], "too_thin")  # the rest: max_depth itself is shallower than min_depth
        keep &= ~shallow
        # Where the hand is lower than the bin walls, both its ends stay inside the bin.
        hand_bottom = pad_height + HAND_ABOVE_TOOL
        span = context.hand_span
        low_hand = np.flatnonzero(keep & (hand_bottom < context.scene.wall_height + config.clearance))
        if low_hand.size:
            ends = np.concatenate(
                [middle[low_hand] + span[0] * directions[low_hand], middle[low_hand] + span[-1] * directions[low_hand]]
            )
            points = context.scene.deproject(ends[:, 0], ends[:, 1], context.depth_at_centre)[:, :2]
            out = np.any(points < context.scene.bin_low, axis=1) | np.any(points > context.scene.bin_high, axis=1)
            walled = low_hand[out[: low_hand.size] | out[low_hand.size :]]
            keep[walled] = False
            refuse(alive[walled], "bin_wall")
        for row in np.flatnonzero(keep):
            index = alive[row]
            found[index] = _Candidate(
                middle[row],
                angles[index],
                (first[index], second[index]),
                width[row],
                top[row],
                pad_height[row],
                margins[index],
                shift[row] / (high[row] - low[row]),
            )
        return found

    def _pad_heights(
        self,
        context: _Context,
        middle: np.ndarray,
        directions: np.ndarray,
        behind: np.ndarray,
        ahead: np.ndarray,
        opening: np.ndarray,
        top: np.ndarray,
    ) -> np.ndarray:
        """The pads' centre height (m) of each hand at ``middle`` (N, 2) whose contacts lie ``behind`` and ``ahead``
        px from it along ``directions`` (N, 2): ``max_depth`` below ``top``, but the open fingers' tips above what
        lies under them (less ``clearance``), and at least 12 mm above the floor."""
        config, pixel = self.config, context.metres_per_pixel
        if len(middle) == 0:
            return np.zeros(0)
        outer = opening / 2.0 / pixel + PAD_THICKNESS / pixel
        # Each open finger's path: from just beyond its contact (not the OOI's own edge) to its outer face, 1 px
        # apart (as np.arange(start, max(start, outer) + 1) counts them), the second finger's the other way.
        paths = []
        for start, sign in ((ahead + 1.5, 1.0), (behind + 1.5, -1.0)):
            along, on_path = _padded_runs(start, np.ceil(np.maximum(start, outer) + 1.0 - start).astype(int))
            paths.append((sign * along, on_path))
        along, on_path = (np.concatenate(parts, axis=1) for parts in zip(*paths))
        across = np.stack([-directions[:, 1], directions[:, 0]], axis=1)
        fingers = (
            middle[:, None, None, :]
            + along[:, :, None, None] * directions[:, None, None, :]
            + context.finger_spread[None, None, :, None] * across[:, None, None, :]
        )
        heights = context.heights_at(fingers.reshape(-1, 2)).reshape(fingers.shape[:3])
        finger_top = np.where(on_path[:, :, None], heights, -np.inf).max(axis=(1, 2))
        return np.maximum(
            np.maximum(top - config.max_depth, finger_top + config.clearance + TIP_BELOW_TOOL),
            context.scene.floor_height + 0.012,
        )

    def _slice_offsets(
        self, profile: np.ndarray, length: np.ndarray, pad_height: np.ndarray, top: np.ndarray
    ) -> np.ndarray:
        """Where (px along each axis, from the contacts' midpoint) the middle of the part of ``profile`` (N, L; the
        first ``length`` entries of each row) that reaches the pads' centre lies; for a thin object, whose top may
        be below the pads' centre, the part ``min_depth`` below its top."""
        reached = profile >= np.minimum(pad_height, top - self.config.min_depth)[:, None]
        first = np.argmax(reached, axis=1)
        last = reached.shape[1] - 1 - np.argmax(reached[:, ::-1], axis=1)
        return (first + last) / 2.0 - (length - 1) / 2.0

    def _to_world(self, scene: SceneObservation, candidate: _Candidate, quality: float) -> PlannedGrasp:
        first, second = candidate.contacts
        depth = float(scene.camera_height - candidate.top)
        world_first = scene.world_point(first[0], first[1], depth)
        world_second = scene.world_point(second[0], second[1], depth)
        axis = world_second - world_first
        middle = (world_first + world_second) / 2.0 + candidate.shift * axis
        return PlannedGrasp(
            centre=(float(middle[0]), float(middle[1]), candidate.top),
            axis_angle=math.atan2(axis[1], axis[0]),
            width=min(PAD_GAP_OPEN, candidate.width + 2 * self.config.width_margin),
            depth=candidate.top - candidate.pad_height,
            quality=quality,
            contacts=((float(first[0]), float(first[1])), (float(second[0]), float(second[1]))),
        )


def _padded_runs(starts: np.ndarray, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``start, start + 1, ...`` of ``lengths`` entries each (as ``np.arange(start, start + length)`` gives
    them), padded to the longest: the values (N, L) and which of them are real (N, L). numpy has no ragged arrays."""
    steps = np.arange(lengths.max())
    return starts[:, None] + steps[None, :], steps[None, :] < lengths[:, None]


class _Context:
    """Per-call precomputation: the OOI's smoothed mask and its gradient, lookups with bounds."""

    def __init__(self, scene: SceneObservation, mask: np.ndarray, config: GraspConfig) -> None:
        self.scene = scene
        self.mask = mask
        self.shape = mask.shape
        self.box, rows, cols = box_and_pixels(mask)
        top, bottom, left, right = self.box
        self.depth_at_centre = float(np.median(scene.depth[rows, cols]))
        self.metres_per_pixel = scene.metres_per_pixel(self.depth_at_centre)
        # The smoothed mask's gradient on a window around the box (the image's edge where it is nearer): a
        # candidate's contacts lie within a pixel of the mask, and the window reaches past them by more than the
        # blur's and the Sobel's kernels, whose borders then see only zeros, as on the whole image: the same values
        # at a fraction of the cost. (Not the distance transform: on a window its floats differ in the last bit,
        # which reorders tied centres.)
        reach = int(math.ceil(4.0 * config.edge_sigma_px)) + WINDOW_MARGIN  # OpenCV's float kernel: 4 sigma a side
        height, width = self.shape
        self.window = (
            max(top - reach, 0),
            min(bottom + reach, height),
            max(left - reach, 0),
            min(right + reach, width),
        )
        around = mask[self.window[0] : self.window[1], self.window[2] : self.window[3]]
        smooth = cv2.GaussianBlur(around.astype(np.float32), (0, 0), config.edge_sigma_px)
        self.gradient_u = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3)
        self.gradient_v = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3)
        distance = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 3)
        self.distance = distance[top:bottom, left:right]  # in the box: it is 0 off the mask
        # Sample offsets (px) across a finger, along and across the hand: fixed for this call's pixel size.
        pixel = self.metres_per_pixel
        self.finger_spread = np.linspace(-PAD_WIDTH / 2.0, PAD_WIDTH / 2.0, 5) / pixel
        self.hand_span = np.linspace(-HAND_HALF_SPAN, HAND_HALF_SPAN, 25) / pixel

    def solid_part(self, rim_depth: float, min_area: float) -> np.ndarray | None:
        """The mask less its cavity, or None where the cavity is smaller than ``min_area`` (m^2; a fingertip's).

        The cavity is what lies ``rim_depth`` (m) or more below the OOI's own height map closed (grey-level closing,
        OpenCV) with a square as wide as the object: the inside of a bowl or of an upright mug, seen from above. A
        closing leaves convex shapes and slopes as they are (a fruit, a tilted box), so only a hollow fills. Planned
        on the rest, the contacts lie on the rim, one finger goes down inside and the footprint check sees the
        cavity's floor (or what lies in it) under that finger."""
        top, bottom, left, right = self.box
        side = max(bottom - top, right - left) | 1  # odd, for a centred kernel
        crop = self.mask[top:bottom, left:right]
        floor = float(self.scene.floor_height)
        heights = np.where(crop, self.scene.heights[top:bottom, left:right], floor).astype(np.float32)
        # Floor around it as far as the closing's erosion looks (half the kernel; the dilation before it only misses
        # floor beyond, which cannot raise a maximum), also where the object meets the image's edge.
        pad = side // 2 + 1
        kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (side, side))
        closed = cv2.morphologyEx(np.pad(heights, pad, constant_values=floor), cv2.MORPH_CLOSE, kernel)
        cavity = crop & (closed[pad:-pad, pad:-pad] - heights >= rim_depth)
        if np.count_nonzero(cavity) * self.metres_per_pixel**2 < min_area:
            return None
        solid = self.mask.copy()
        solid[top:bottom, left:right] &= ~cavity
        return solid

    def centres(self, count: int) -> list[np.ndarray]:
        """Deterministic grasp centres: mask pixels deep inside the mask, spread over it."""
        rows, cols = np.nonzero(self.distance > 0)
        order = np.argsort(-self.distance[rows, cols], kind="stable")
        rows, cols = rows + self.box[0], cols + self.box[2]
        pool = order[: max(count, len(order) // 3)]
        picks = pool[np.linspace(0, len(pool) - 1, min(count, len(pool))).astype(int)]
        return [np.array([float(cols[i]), float(rows[i])]) for i in picks]

    def thin_centres(self, count: int, max_width: float, spacing: float) -> list[np.ndarray]:
        """Up to ``count`` centres on the parts of the mask narrower than ``max_width`` (m) beside a part too wide for
        it: a mug's handle beside its body, which the deep centres of :meth:`centres` never reach (none for a
        mask that is narrower everywhere, whose deep centres already lie on what the hand fits). Those parts
        are what a morphological opening with a disc of radius ``max_width / 2`` removes (computed with two
        distance transforms: erode = distance > r, dilate = distance to the eroded set <= r). Deepest first,
        at least ``spacing`` (m) apart, and at least 2 px from the edge (not the slivers an opening leaves at
        corners)."""
        radius = max_width / 2.0 / self.metres_per_pixel
        top, bottom, left, right = self.box  # the opening lies inside the mask: its bounding box suffices
        distance = self.distance
        eroded = (distance <= radius).astype(np.uint8)  # zeros where the disc fits
        if eroded.all():
            return []  # no part is too wide: the deep centres already lie on what the hand fits
        opened = cv2.distanceTransform(eroded, cv2.DIST_L2, 3) <= radius
        rows, cols = np.nonzero(self.mask[top:bottom, left:right] & ~opened & (distance >= 2.0))
        order = np.argsort(-distance[rows, cols], kind="stable")
        points = np.stack([cols[order] + left, rows[order] + top], axis=1).astype(float)
        gap = spacing / self.metres_per_pixel
        kept: list[np.ndarray] = []
        while len(points) and len(kept) < count:  # greedy: the deepest point left, then drop those too near it
            kept.append(points[0])
            points = points[np.hypot(*(points - points[0]).T) >= gap]
        return kept

    def _index(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cols = np.rint(points[:, 0]).astype(np.intp)
        rows = np.rint(points[:, 1]).astype(np.intp)
        valid = (rows >= 0) & (rows < self.shape[0]) & (cols >= 0) & (cols < self.shape[1])
        rows[~valid] = 0
        cols[~valid] = 0
        return rows, cols, valid

    def mask_at(self, points: np.ndarray) -> np.ndarray:
        rows, cols, valid = self._index(points)
        return self.mask[rows, cols] & valid

    def heights_at(self, points: np.ndarray) -> np.ndarray:
        """Heights (m) at pixel points; outside the image counts as a wall (infinitely high)."""
        rows, cols, valid = self._index(points)
        return np.where(valid, self.scene.heights[rows, cols], np.inf)

    def gradients_at(self, points: np.ndarray) -> np.ndarray:
        """The smoothed mask's gradient (N, 2) at pixel points (N, 2) (u, v), NaN outside its window (no contact
        lies there)."""
        rows, cols, valid = self._index(points)
        top, bottom, left, right = self.window
        valid &= (rows >= top) & (rows < bottom) & (cols >= left) & (cols < right)
        rows, cols = np.where(valid, rows - top, 0), np.where(valid, cols - left, 0)
        gradients = np.stack([self.gradient_u[rows, cols], self.gradient_v[rows, cols]], axis=1).astype(float)
        gradients[~valid] = np.nan
        return gradients
