"""Named constants and scene parameters of the synthetic street generator.

Every number that shapes a scene lives here, either as a module constant (fixed
conventions: encodings, class ids, KITTI-like camera) or as a field of
:class:`SceneParams` (the street, the traffic and the hard cases, with
documented defaults). Units: metres, frames (0.1 s), radians unless a name says
otherwise. Axes follow KITTI: x right, y down, z forward.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

# --- Fixed conventions (outside code reads files written with these) --------

#: Left-to-right colour camera baseline in metres (KITTI-like).
STEREO_BASELINE_M = 0.54
#: Time between frames in seconds (KITTI records at 10 Hz).
FRAME_INTERVAL_S = 0.1
#: Focal length in pixels per pixel of image width (KITTI 07 at 256x512:
#: 489.23 / 512).
FX_PER_WIDTH = 0.9555
#: Principal point as a fraction of width / height (KITTI 07 at 256x512).
CX_PER_WIDTH = 0.485
CY_PER_HEIGHT = 0.495
#: Height of the camera's optical centre above the road in metres.
CAMERA_HEIGHT_M = 1.65

#: KITTI-MOTS class ids and the factor of the instance PNG encoding
#: ``value = class_id * 1000 + track_id``.
CLASS_CAR = 1
CLASS_PEDESTRIAN = 2
CLASS_NAMES = {CLASS_CAR: "car", CLASS_PEDESTRIAN: "pedestrian"}
INSTANCE_CLASS_FACTOR = 1000

# The depth PNG encodings (KITTI annotated depth, DVSO) are those of the
# readers: datagen/readers/depth_targets.py.

#: Names of the motion kinds written to ``instances.json``.
MOTION_SAME = "same_direction"
MOTION_ONCOMING = "oncoming"
MOTION_CROSSING = "crossing"
MOTION_LINE_OF_SIGHT = "line_of_sight"
MOTION_PARKED = "parked"

#: Names of the hard cases every scene of >= HARD_CASE_FRAMES frames contains.
HARD_NEAR_MOVING = "near_moving"
HARD_NEAR_PARKED = "near_parked"
HARD_SLOW_ONCOMING = "slow_oncoming"
HARD_LINE_OF_SIGHT = "line_of_sight"
HARD_PLAIN_MOVING = "plain_moving"
HARD_PLAIN_PARKED = "plain_parked"
HARD_OCCLUDED_PARKED = "occluded_parked"
HARD_CROSSING = "crossing"
HARD_CASES = (
    HARD_NEAR_MOVING,
    HARD_NEAR_PARKED,
    HARD_SLOW_ONCOMING,
    HARD_LINE_OF_SIGHT,
    HARD_PLAIN_MOVING,
    HARD_PLAIN_PARKED,
    HARD_OCCLUDED_PARKED,
    HARD_CROSSING,
)
#: The small-mover cases (issue 26), placed only when the scene parameters ask
#: for them (the ``small-movers`` scenario): they last the whole sequence.
HARD_FAR_ONCOMING = "far_oncoming"
HARD_CROSSING_PEDESTRIAN = "crossing_pedestrian"
HARD_PARKED_BESIDE_MOVER = "parked_beside_mover"
SMALL_MOVER_CASES = (HARD_FAR_ONCOMING, HARD_CROSSING_PEDESTRIAN, HARD_PARKED_BESIDE_MOVER)
#: Image size (H, W) at which the small movers' pixel sizes are given; the
#: scene geometry does not depend on the image size (``fx`` is a share of W),
#: so at another size an object covers about (W / 512)^2 times as many pixels.
REFERENCE_SIZE = (256, 512)
#: The hard cases are staged within the first this many frames.
HARD_CASE_FRAMES = 10
#: "Near" means visible surface closer than this (camera z, metres).
NEAR_DEPTH_M = 5.0


@dataclass(frozen=True)
class SceneParams:
    """Parameters of the street, the camera motion and the traffic.

    Defaults give a narrow two-way city street with parking on both sides, as
    in KITTI's residential sequences. Ranges are ``(low, high)`` for uniform
    draws from the scene's seeded generator.

    Attributes:
        lane_width_m: Width of each driving lane. The camera drives in the
            centre of the right lane (x = 0); the oncoming lane is centred at
            ``-lane_width_m``.
        parking_width_m: Width of the parking lane on each side.
        sidewalk_width_m: Width of the sidewalks between kerb and facades.
        setback_m: Extra distance of the facades behind the sidewalk, drawn
            once per side.
        block_length_m: Length of one building (facade block) along the street.
        block_height_m: Height of one building.
        side_street_width_m: Width of a side street (the gap in both facades
            at an intersection).
        side_street_depth_m: How far a side street can be seen into before
            its back wall.
        first_intersection_m: Distance ahead of the first camera position of
            the first intersection's centre (a crossing car appears there).
        intersection_spacing_m: Distance between later intersections.
        camera_speed: Mean camera speed in m/frame.
        camera_speed_wobble: Amplitude of the slow speed variation, m/frame.
        lateral_wobble_m: Amplitude of the sideways weaving within the lane.
        lateral_period_m: Travel distance of one weaving period.
        yaw_jitter_rad / pitch_jitter_rad / roll_jitter_rad: Amplitudes of the
            small attitude oscillations (steering noise, suspension).
        car_length_m / car_width_m / car_body_height_m / cabin_height_m:
            Car dimension ranges; a car is a body box plus a cabin box.
        van_probability: Chance a filler car is a van (one tall box).
        pedestrian_height_m: Pedestrian height range (thin cuboid plus head).
        plain_probability: Chance a filler car is plain-coloured.
        parking_gap_m: Free space between parked cars at the kerb.
        parking_occupancy: Share of kerb stretches that hold cars at all.
        near_oncoming_speed: Speed of the oncoming car that passes the
            camera closely early in the scene (m/frame).
        near_oncoming_pass_frame: Frame at which that car's front passes the
            camera.
        slow_oncoming_speed: Speed of the guaranteed slow oncoming car.
        slow_oncoming_start_m: Its initial distance ahead (front, metres).
        line_of_sight_gap_m: Initial distance of the far car ahead in the
            camera's lane.
        line_of_sight_speed_delta: Its speed minus the camera's mean speed.
        crossing_speed: Speed of crossing cars (m/frame).
        near_parked_start_m: Initial distance of the rear of the parked car
            the camera passes closely in the first frames.
        oncoming_speed: Speed range of filler oncoming cars.
        oncoming_spacing_m: Spacing of filler oncoming cars.
        crawler_speed: Speed of the car creeping along the right parking
            lane in the camera's direction (looking for a space), m/frame.
        crawler_start_m: Its initial distance ahead (rear, metres).
        walker_speed: Speed of pedestrians walking along the sidewalk.
        walkers: Mean number of walking pedestrians per 100 m of route. Off
            by default: a pedestrian walking along the line of sight at
            1.2-2 m/s changes depth by 1-2% per frame, below what any of the
            three moving-pixel tests can see at 10 Hz, and it is not one of
            the hard cases the scenes are built to contain.
        standing_pedestrians: Number of standing pedestrians per 100 m.
        populate_ahead_m: How far beyond the last camera position objects are
            placed.
        collision_margin_m: Minimum clearance between object footprints.
        exposure_jitter: Standard deviation of the per-frame exposure factor.
        noise_sigma: Standard deviation of the per-image Gaussian pixel noise,
            in grey levels (0..255).
        sun_elevation_rad: Range of the sun's elevation above the horizon.
        far_oncoming_cars: Small-mover case: oncoming cars far over the
            whole sequence, placed so that their largest projected size (at
            the last frame, at ``REFERENCE_SIZE``) is drawn from
            ``far_oncoming_peak_pixels`` (0 = none, the default scenes).
        far_oncoming_peak_pixels: That size range, pixels at ``REFERENCE_SIZE``.
        far_oncoming_speed: Their speed range (m/frame).
        crossing_pedestrians: Small-mover case: pedestrians crossing the
            carriageway ahead at walking speed for the whole sequence
            (0 = none).
        crossing_pedestrian_speed: Their speed range (m/frame; 1-1.5 m/s).
        crossing_pedestrian_peak_pixels: Their largest projected size range,
            pixels at ``REFERENCE_SIZE``.
        parked_beside_movers: Small-mover case: beside each far oncoming car
            a parked car at the left kerb (next to it in the image when they
            are level), beside each crossing pedestrian a standing one where
            it came from.
    """

    lane_width_m: float = 3.0
    parking_width_m: float = 2.2
    sidewalk_width_m: float = 3.0
    setback_m: tuple[float, float] = (0.0, 3.0)
    block_length_m: tuple[float, float] = (8.0, 24.0)
    block_height_m: tuple[float, float] = (6.0, 18.0)
    side_street_width_m: tuple[float, float] = (9.0, 12.0)
    side_street_depth_m: float = 28.0
    first_intersection_m: tuple[float, float] = (20.0, 24.0)
    intersection_spacing_m: tuple[float, float] = (70.0, 130.0)

    camera_speed: tuple[float, float] = (0.9, 1.1)
    camera_speed_wobble: float = 0.05
    lateral_wobble_m: tuple[float, float] = (0.05, 0.25)
    lateral_period_m: tuple[float, float] = (40.0, 90.0)
    yaw_jitter_rad: float = 0.008
    pitch_jitter_rad: float = 0.004
    roll_jitter_rad: float = 0.003

    car_length_m: tuple[float, float] = (3.9, 4.8)
    car_width_m: tuple[float, float] = (1.70, 1.90)
    car_body_height_m: tuple[float, float] = (0.85, 1.0)
    cabin_height_m: tuple[float, float] = (0.42, 0.55)
    van_probability: float = 0.12
    pedestrian_height_m: tuple[float, float] = (1.60, 1.90)
    plain_probability: float = 0.3

    parking_gap_m: tuple[float, float] = (0.8, 7.0)
    parking_occupancy: float = 0.55

    near_oncoming_speed: tuple[float, float] = (0.85, 1.3)
    near_oncoming_pass_frame: tuple[float, float] = (5.0, 8.0)
    slow_oncoming_speed: tuple[float, float] = (0.5, 0.8)
    slow_oncoming_start_m: tuple[float, float] = (24.0, 40.0)
    line_of_sight_gap_m: tuple[float, float] = (34.0, 46.0)
    line_of_sight_speed_delta: tuple[float, float] = (-0.03, 0.12)
    crossing_speed: tuple[float, float] = (0.5, 0.9)
    near_parked_start_m: tuple[float, float] = (5.0, 8.5)
    oncoming_speed: tuple[float, float] = (0.6, 1.3)
    oncoming_spacing_m: tuple[float, float] = (25.0, 45.0)
    crawler_speed: tuple[float, float] = (0.25, 0.5)
    crawler_start_m: tuple[float, float] = (14.0, 30.0)
    walker_speed: tuple[float, float] = (0.12, 0.2)
    walkers: float = 0.0
    standing_pedestrians: float = 4.0
    populate_ahead_m: float = 90.0
    collision_margin_m: float = 0.5

    exposure_jitter: float = 0.01
    noise_sigma: float = 1.5
    sun_elevation_rad: tuple[float, float] = (0.5, 1.0)

    far_oncoming_cars: int = 0
    far_oncoming_peak_pixels: tuple[float, float] = (950.0, 1450.0)
    far_oncoming_speed: tuple[float, float] = (0.6, 1.3)
    crossing_pedestrians: int = 0
    crossing_pedestrian_speed: tuple[float, float] = (0.1, 0.15)
    crossing_pedestrian_peak_pixels: tuple[float, float] = (360.0, 580.0)
    parked_beside_movers: bool = False


#: The parameters :func:`datagen.synth.synthesize` uses by default.
DEFAULT_PARAMS = SceneParams()
#: The default scenes plus the small-mover cases of issue 26: a far oncoming
#: car, two pedestrians crossing at walking speed, and a parked object of the
#: same class beside each.
SMALL_MOVERS_PARAMS = dataclasses.replace(
    DEFAULT_PARAMS, far_oncoming_cars=1, crossing_pedestrians=2, parked_beside_movers=True
)
#: Scenario name -> scene parameters (``datagen synth --scenario``).
SCENARIOS = {"default": DEFAULT_PARAMS, "small-movers": SMALL_MOVERS_PARAMS}
