"""The parameters of ``fmm-dwa`` (``[params.fmm-dwa]``): the ``fmm`` global path's and the
Dynamic Window local planner's (:mod:`desmrta_builtins.dwa`), each with its default and
why in ``docs/model.md``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from desmrta import spec_field
from desmrta_builtins.navigation import FMMParams


@dataclass(frozen=True)
class DWAParams(FMMParams):
    """Parameters of ``fmm-dwa`` (``[params.fmm-dwa]``): the ``fmm`` global path's, and the
    local planner's. The paper gives the MBot's footprint and speed; the rest are ours."""

    accel_mps2: float = spec_field(
        1.0, gt=0.0, le=10.0, doc="acceleration limit per axis (the dynamic window)"
    )
    horizon_s: float = spec_field(1.5, gt=0.0, le=5.0, doc="rollout horizon of each sample")
    rollout_step_s: float = spec_field(0.1, gt=0.0, le=1.0, doc="time between rollout points")
    samples: int = spec_field(7, ge=2, le=25, doc="velocity samples per axis of the window")
    laser_range_m: float = spec_field(4.0, gt=0.0, doc="range of the lasers (360°)")
    person_radius_m: float = spec_field(0.25, ge=0.0, le=1.0, doc="a person's body radius")
    person_margin_m: float = spec_field(
        0.2, ge=0.0, le=2.0, doc="clearance kept beyond robot + person radii"
    )
    robot_margin_m: float = spec_field(
        0.1, ge=0.0, le=2.0, doc="clearance kept beyond two robots' radii"
    )
    goal_tolerance_m: float = spec_field(
        0.05, gt=0.0, le=0.4, doc="arrived when this close to the end of the path"
    )
    resume_progress_m: float = spec_field(
        0.05, ge=0.0, doc="a waiting robot sets off when a rollout gains this much"
    )
    set_off_speed_mps: float = spec_field(
        0.1,
        ge=0.0,
        le=1.0,
        doc="a robot this slow sets off only on a rollout clear of every walking person",
    )
    min_speed_mps: float = spec_field(
        0.1,
        ge=0.0,
        le=1.0,
        doc="no sample slower than this but standing and the hardest braking: the robot "
        "drives at least this fast or stands (base_local_planner's min_vel_trans)",
    )
    track_gate_m: float = spec_field(
        0.5,
        gt=0.0,
        le=2.0,
        doc="a laser return takes the velocity of the robot's track nearest it within this",
    )
    social_sigma_m: float = spec_field(
        0.5, gt=0.0, doc="σ of the social Gaussian in the social cost (SPEC §6: σ_s)"
    )
    social_range_m: float = spec_field(6.0, gt=0.0, doc="tracked people farther are ignored")
    weight_progress: float = spec_field(1.0, ge=0.0, doc="score of progress along the plan")
    weight_path: float = spec_field(0.5, ge=0.0, doc="cost per metre off the global path")
    weight_social: float = spec_field(1.0, ge=0.0, doc="cost of expected social cost")
    weight_obstacle: float = spec_field(0.5, ge=0.0, doc="cost of nearness to laser returns")
    obstacle_ramp_m: float = spec_field(
        0.5, gt=0.0, doc="laser returns closer than clearance + this add nearness cost"
    )
    weight_speed: float = spec_field(0.1, ge=0.0, doc="score of speed")
    scan_velocity: bool = spec_field(
        True,
        doc="a return no track predicts walking takes its velocity from the previous laser "
        "scan (the nearest previous return within track_gate_m)",
    )
    backend: Literal["numpy", "numba"] = spec_field(
        "numba",
        doc="numba: the rollouts and scoring as one compiled loop (dwa_compiled), the same "
        "commands; numpy: vectorised passes, the reference",
    )
