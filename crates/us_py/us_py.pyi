"""Type stubs of `us_py`, the pyo3 bindings of the `us` simulator, robot model,
sonographer and MCAP log reader. Arrays are numpy float64 unless noted;
quaternions are [w, x, y, z] with w >= 0; poses are the probe in `base`."""

from collections.abc import Sequence
from os import PathLike
from typing import Any, TypedDict, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "__version__",
    "Robot",
    "Env",
    "EnvSnapshot",
    "VecEnv",
    "read_log",
    "write_synthetic_log",
    "record_demos",
    "scan_metrics",
    "FAILURE_MODES",
    "EVALUATION_SEED_START",
    "TGC_DB_PER_CM_MHZ",
]
__version__: str

_F64 = npt.NDArray[np.float64]
_F32 = npt.NDArray[np.float32]
_U8 = npt.NDArray[np.uint8]
_I64 = npt.NDArray[np.int64]
_Bool = npt.NDArray[np.bool_]
_ArrayLike = npt.ArrayLike

class _EnvelopeGeometry(TypedDict):
    """Where `Env.envelope()`'s samples lie (the fan of the probe frame)."""

    n_lines: int
    n_samples: int
    line_angle_rad: _F64  # (n_lines,) from the probe axis, > 0 towards +x
    depth_m: _F64  # (n_samples,) below the face, along a line
    radius_m: float  # array curvature: the apex is this far behind the face
    frequency_mhz: float

class _Observation(TypedDict):
    """What `Env.reset`/`Env.step` return; `position` is hidden from the policy."""

    image: _U8  # (224, 224), row 0 at the transducer face
    orientation: _F64  # (4,) [w, x, y, z], probe in base
    wrench: _F64  # (6,) [fx, fy, fz, tx, ty, tz] in ft_sensor
    position: _F64  # (3,) m, probe in base
    time_ns: int

class _StepInfo(TypedDict):
    """Ground truth and controller bookkeeping of one `Env.step`."""

    acceptable: bool
    distance_m: float
    angle_rad: float
    centroid_offset_mm: float
    normal_force_n: float
    max_normal_force_n: float
    done: bool
    executed_action: _F64  # (7,)
    rejected_actions: int  # since reset
    clamped_actions: int  # clamp events since reset
    status: str  # accepted | clamped | rejected_non_finite | rejected_degenerate
    force_setpoint_n: float
    time_ns: int

class _GroundTruth(TypedDict):
    """`Env.ground_truth()`: errors of the current pose from the standard plane."""

    acceptable: bool
    distance_m: float
    angle_rad: float
    centroid_offset_mm: float
    out_of_plane_m: float
    kidney_visible_fraction: float
    normal_force_n: float
    contact_fraction: float
    target_in_probe_m: _F64  # (3,) standard position in the probe frame: +x array, +y across
    breath_held: bool  # the patient holds their breath now (breath-hold protocol)
    judgement: tuple[str, int]  # how success is judged: (held_to_end | last_cycle | during_hold, steps)

class _Episode(TypedDict):
    """One episode of `read_log`; per-sample arrays have N rows, C-contiguous."""

    images: _U8  # (N, 224, 224)
    orientation: _F64  # (N, 4)
    wrench: _F64  # (N, 6)
    position: _F64  # (N, 3)
    action: _F64  # (N, 7) executed (P[i+1]-P[i], O[i+1]-O[i])
    joints: _F64  # (N, 6)
    joint_velocities: _F64  # (N, 6)
    label: _U8  # (N,) 1 = acceptable standard plane
    action_executed: _Bool  # (N,)
    time_ns: _I64  # (N,)
    distance_m: _F64  # (N,)
    angle_rad: _F64  # (N,)
    centroid_offset_mm: _F64  # (N,)
    quality: _F64  # (N,) NaN where not logged
    phantom_seed: int
    index: int
    start_time_ns: int
    end_time_ns: int | None
    outcome: str | None
    start_position: _F64  # (3,)
    start_orientation: _F64  # (4,)
    joint_names: list[str]
    num_samples: int

@final
class Robot:
    """The UR5e with F/T sensor and probe (or any serial-chain URDF); poses in base."""

    def __new__(cls, urdf_path: str | None = None) -> Robot: ...
    @property
    def name(self) -> str: ...
    @property
    def dof(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def link_names(self) -> list[str]: ...
    @property
    def root_frame(self) -> str: ...
    @property
    def joint_limits(self) -> _F64:
        """(dof, 2) [lower, upper], rad."""
    def fk(self, q: _ArrayLike, link: str = "probe") -> tuple[_F64, _F64]:
        """(position (3,), orientation (4,) [w,x,y,z]) of `link` in base."""
    def jacobian(self, q: _ArrayLike, link: str = "probe") -> _F64:
        """(6, dof) geometric Jacobian, rows vx, vy, vz, wx, wy, wz in base."""
    def manipulability(self, q: _ArrayLike, link: str = "probe") -> float: ...
    def ik(
        self,
        position: _ArrayLike,
        orientation: _ArrayLike,
        seed: _ArrayLike | None = None,
        link: str = "probe",
    ) -> _F64:
        """(dof,) joints within limits closest to `seed`; ValueError if unreachable."""

@final
class EnvSnapshot:
    """An opaque saved env state (see `Env.snapshot`)."""

@final
class Env:
    """One simulated patient, UR5e and probe."""

    def __new__(cls, config_toml: str | None = None, config_path: str | None = None) -> Env: ...
    def reset(
        self,
        phantom_seed: int,
        start_seed: int = 0,
        start_pose: tuple[_ArrayLike, _ArrayLike] | None = None,
    ) -> _Observation:
        """Starts an episode at a start drawn from `start_seed` (the config's `[start]`
        ranges), or at `start_pose` = (position (3,), orientation [w,x,y,z]) in base."""
    def step(self, action: _ArrayLike) -> tuple[_Observation, _StepInfo]:
        """Executes a (7,) per-sample action [dpx,dpy,dpz,dow,dox,doy,doz] over one
        control period."""
    def set_control_rate_hz(self, hz: float) -> None: ...
    def set_render_images(self, on: bool) -> None: ...
    def envelope(self) -> _F32:
        """float32 (n_lines, n_samples): the linear envelope before log compression (after
        PSF, TGC and gain) of the current state, i.e. of the image last returned; liver with
        its attenuation compensated has unit mean power."""
    def envelope_geometry(self) -> _EnvelopeGeometry: ...
    def set_tgc(self, on: bool) -> None:
        """Time-gain compensation on/off from now on (config key `probe.tgc` at creation);
        `config_toml` follows."""
    @property
    def tgc(self) -> bool: ...
    def snapshot(self) -> EnvSnapshot: ...
    def restore(self, snapshot: EnvSnapshot) -> None: ...
    def sonographer_action(self) -> _F64:
        """(7,) the noise-free sonographer's per-sample action for the current state."""
    def ground_truth(self) -> _GroundTruth: ...
    def observation(self) -> _Observation: ...
    def visible_fraction_at(self, position: _ArrayLike, orientation: _ArrayLike) -> _F64:
        """(N,) the kidney's visible section the probe would see at each pose (N, 3), (N, 4)
        [w,x,y,z] in base, the phantom and time as now (the probe does not move)."""
    def standard_plane(self) -> tuple[_F64, _F64]:
        """(position (3,), orientation (4,)) of the standard plane in base now."""
    def probe_pose(self) -> tuple[_F64, _F64]:
        """(position (3,), orientation (4,)) of the probe in base now."""
    @property
    def joints(self) -> _F64: ...
    @property
    def control_rate_hz(self) -> float: ...
    @property
    def sample_rate_hz(self) -> float: ...
    @property
    def time_ns(self) -> int: ...
    @property
    def config_toml(self) -> str: ...

@final
class VecEnv:
    """`num_envs` envs stepped in parallel (rayon, GIL released); arrays stacked on axis 0."""

    def __new__(
        cls, num_envs: int, config_toml: str | None = None, config_path: str | None = None
    ) -> VecEnv: ...
    @property
    def num_envs(self) -> int: ...
    def __len__(self) -> int: ...
    def reset(self, phantom_seeds: _ArrayLike, start_seeds: _ArrayLike) -> dict[str, Any]:
        """Stacked observation: image (n,224,224) uint8, orientation (n,4), wrench (n,6),
        position (n,3), time_ns (n,)."""
    def step(self, actions: _ArrayLike) -> tuple[dict[str, Any], dict[str, Any]]:
        """actions (n, 7) -> (stacked observation, info dict of (n,) / (n, 7) arrays)."""
    def sonographer_actions(self) -> _F64:
        """(n, 7)."""
    def teacher_actions(self) -> _F64:
        """(n, 7): each env's searching teacher (noise-free, remembers its scan since reset;
        call once per control step)."""
    def set_control_rate_hz(self, hz: float) -> None: ...
    def set_render_images(self, on: bool) -> None: ...
    def ground_truth(self) -> dict[str, Any]: ...
    @property
    def control_rate_hz(self) -> float: ...
    @property
    def sample_rate_hz(self) -> float: ...

def read_log(path: str | PathLike[str]) -> list[_Episode]:
    """One dict per episode of a `us` MCAP recording (recovers damaged files)."""

def write_synthetic_log(
    path: str | PathLike[str], episodes: int = 2, samples: int = 20, compression: str = "zstd"
) -> str:
    """Writes a deterministic synthetic recording (see us_log::synthetic); returns the path."""

def record_demos(
    out_path: str | PathLike[str], num_demos: int, config_toml: str | None = None, seed: int = 0
) -> str:
    """Records sonographer demonstrations into an MCAP log; returns the path."""

#: Why a failed scan failed, in the order checked (us_sim::metrics::FailureMode).
FAILURE_MODES: list[str]
#: Phantom seeds from here on are held-out evaluation patients (us_sim::phantom).
EVALUATION_SEED_START: int
#: Attenuation the time-gain compensation undoes, dB/cm/MHz one way (us_sim::ultrasound):
#: with TGC the envelope at depth d is 10**(TGC_DB_PER_CM_MHZ * f_MHz * d_cm / 10) times larger.
TGC_DB_PER_CM_MHZ: float

def scan_metrics(
    acceptable: Sequence[bool],
    q: _ArrayLike,
    force_n: _ArrayLike,
    distance_m: _ArrayLike,
    visible: _ArrayLike,
    contact: _ArrayLike,
    start_distance_m: float,
    start_target_in_probe_m: _ArrayLike,
    final_distance_m: float,
    final_angle_rad: float,
    final_centroid_offset_mm: float,
    breath_held: Sequence[bool] = (),
    judgement: tuple[str, int] = ("held_to_end", 0),
) -> dict[str, Any]:
    """Per-scan metrics of the evaluation (us_sim::metrics, shared with the Rust loop);
    ``breath_held`` (one per step, or empty) and ``judgement`` (``ground_truth()``'s) judge a
    breathing patient's scan."""
