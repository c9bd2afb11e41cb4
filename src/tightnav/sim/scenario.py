"""A ready-made simulated drive: trajectory, IMU, GNSS (RINEX read back) and matching settings.

:func:`mems_drive` builds the scenario the filter tests and benchmarks run on, in one call:

- a drive near Stuttgart from :data:`DRIVE_START` (2023-01-08 10:00 GPS, 15 m/s, heading 45°)
  through motion segments (default :data:`DRIVE_SEGMENTS`: 5 minutes of turns with bank and
  speed changes between 15 and 20 m/s; :data:`DRIVE_BLOCK` is the 300 s block that longer
  drives repeat), nodes at ``rate_hz`` (:func:`tightnav.sim.trajectory.build_trajectory`);
- the IMU of that trajectory at ``rate_hz`` with the errors of an IMU model (default the
  ``industrial-mems`` preset; with ``modelled_errors_only`` its scale factors and
  misalignments removed, leaving the biases and noise a 17-state filter models),
  :func:`tightnav.sim.imu.simulate_imu`;
- GNSS observations of the antenna (IMU position plus ``C_b_e l``, velocity plus
  ``C_b_e (omega_eb_b × l)`` for the lever arm ``l``, body FRD) every ``gnss_interval_s`` from
  2 s after the start to 1 s before the end, on the broadcast ephemerides of the shipped
  Spirent sample (GPS + Galileo, usable for about ±2 h around 10:00),
  :func:`tightnav.sim.gnss.simulate_gnss`; written as RINEX 3 to a temporary directory, read
  back and turned into per-epoch observables, as a real receiver file would be;
- :attr:`DriveScenario.spp`, the single point solution of those observables (equal weighting),
  solved on first use;
- :meth:`DriveScenario.filter_options`: the run options (:class:`tightnav.options.Options`,
  the one options tree that ``sim`` and ``fusion`` both read; ``sim`` imports no ``fusion``)
  that match the simulation (process noise from :func:`tightnav.imu.errors.filter_psds` of
  the IMU model, measurement sigmas of the GNSS simulation, the lever arm, the systems):
  ``run_tc(sc.gobs, sc.nav, sc.imu, sc.filter_options("iae"))``.

With ``base=True`` (or a ``base_position_llh``) a static base receiver is simulated too, on
the same epochs, with its own clock, noise and seed (``base_seed``), by default
:data:`DEFAULT_BASE_OFFSET_ENU_M` from the drive start (:attr:`DriveScenario.base_sim`,
:attr:`DriveScenario.base_gobs`); :meth:`DriveScenario.write_files` writes the rover and base
RINEX, the IMU CSV and the truth for runs from files, and :func:`rtk_drive` is the
carrier-phase drive of the RTK benchmark (slips, an outage, a base a few km away).

Everything is seeded (``imu_seed``, ``gnss_seed``): the same arguments give the same records bit
for bit. :meth:`DriveScenario.with_gnss` re-simulates only the GNSS (outliers, clock jumps,
outages, …) on the same trajectory and IMU record.

Example::

    from tightnav.fusion.engine import run_tc
    from tightnav.sim.scenario import mems_drive

    sc = mems_drive(outliers=0.05)
    sol = run_tc(sc.gobs, sc.nav, sc.imu, sc.filter_options("mls"))
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ..constants import C_MPS, F_L1_HZ
from ..frames import C_e_enu, ecef_to_geodetic, geodetic_to_ecef
from ..gnss.observables import GnssObservables, ObservableOptions, build_observables
from ..gnss.rinex.nav import NavData, read_nav
from ..gnss.rinex.obs import read_obs
from ..gnss.spp import SppOptions, SppResult, solve_spp
from ..imu.data import ImuData
from ..imu.errors import ImuErrorModel, filter_psds, preset
from ..options import Options
from ..time import calendar_to_gps_seconds
from .gnss import (
    GnssSimConfig,
    Outage,
    SimulatedGnss,
    Slip,
    base_config,
    simulate_gnss,
    write_rinex,
)
from .imu import simulate_imu
from .trajectory import (
    Accelerate,
    Segment,
    Start,
    Static,
    Stop,
    Straight,
    Trajectory,
    Turn,
    build_trajectory,
)

#: Directory of the shipped Spirent sample (broadcast GPS and Galileo navigation files).
SAMPLE_DIR = Path(__file__).resolve().parents[1] / "data" / "sample" / "spirent_rose"
#: The default navigation files: GPS and Galileo broadcast ephemerides of 2023-01-08 10:00 GPS.
SAMPLE_NAV_PATHS = (SAMPLE_DIR / "RINEX_GN_Spirent.23N", SAMPLE_DIR / "RINEX_EN_Spirent.23L")
#: Start time of the drive: 2023-01-08 10:00:00 GPS, in GPS seconds.
DRIVE_T0_GPS_S = float(calendar_to_gps_seconds(2023, 1, 8, 10, 0, 0.0))
#: Start of the drive: near Stuttgart, 320 m, heading 45°, 15 m/s.
DRIVE_START = Start(48.78, 9.18, 320.0, heading_deg=45.0, speed_mps=15.0, t_gps_s=DRIVE_T0_GPS_S)
#: The 5-minute drive (300 s): straights, ±90° and 180° turns (two with ±5° bank), speed
#: 15 → 20 → 15 m/s.
DRIVE_SEGMENTS: tuple[Segment, ...] = (
    Straight(40),
    Turn(20, 90, bank_deg=5),
    Straight(40),
    Accelerate(10, 5),
    Turn(30, -180, bank_deg=-5),
    Straight(60),
    Turn(20, 90),
    Straight(40),
    Accelerate(10, -5),
    Straight(30),
)
#: The same manoeuvres as a 300 s block that starts on a longer straight (60 s) and ends on a
#: short one (10 s), for longer drives (``DRIVE_BLOCK * 12`` is one hour; the heading returns to
#: the start value after each block).
DRIVE_BLOCK: tuple[Segment, ...] = (Straight(60), *DRIVE_SEGMENTS[1:-1], Straight(10))
#: Start of the stop-and-go drive: the place and time of :data:`DRIVE_START`, at rest,
#: heading 30°.
STOP_AND_GO_START = Start(48.78, 9.18, 320.0, heading_deg=30.0, t_gps_s=DRIVE_T0_GPS_S)
#: A stop-and-go drive for still detection (241 s): rest, a fast leg and turn, stops, and
#: slow legs at constant 0.5-1.5 m/s, some turning at ~4.5°/s, with rests between.
STOP_AND_GO_SEGMENTS: tuple[Segment, ...] = (
    Static(20),
    Accelerate(8, 8.0),
    Straight(10),
    Turn(10, 90),
    Stop(8),
    Static(15),
    Accelerate(4, 1.0),
    Straight(15),  # 1 m/s, constant
    Turn(20, 90),  # 1 m/s, 4.5 deg/s
    Stop(3),
    Static(10),
    Accelerate(3, 0.5),
    Straight(10),  # 0.5 m/s
    Turn(15, -60),  # 0.5 m/s, 4.6 deg/s
    Accelerate(3, 1.0),
    Straight(10),  # 1.5 m/s
    Stop(4),
    Static(10),
)
#: Lever arm from the IMU to the antenna, body FRD (m): 1.2 m, antenna above and ahead.
DRIVE_LEVER_ARM_M = (0.5, 0.2, -1.0)

#: Initial filter uncertainties of :meth:`DriveScenario.filter_options`, sized for the
#: ``industrial-mems`` preset (50 deg/h, 2 mg turn-on biases) and an SPP start.
INITIAL_SIGMAS: dict[str, Any] = {
    "init_gyro_bias_sd_radps": float(np.radians(100.0 / 3600.0)),
    "init_accel_bias_sd_mps2": 5e-3 * 9.80665,
    "init_att_sd_rad": (float(np.radians(1.0)), float(np.radians(1.0)), float(np.radians(2.0))),
    "init_pos_sd_m": 5.0,
    "init_vel_sd_mps": 0.2,
}
#: Receiver clock process noise of :meth:`DriveScenario.filter_options` (m²/s, m²/s³): above
#: the simulated clock's (0.01, 0.04).
CLOCK_PSDS: dict[str, float] = {"clock_phase_psd_m2ps": 0.1, "clock_freq_psd_m2ps3": 0.1}


#: Default base station of :func:`mems_drive` (``base=True``): east, north, up of the drive
#: start (m), 3.6 km away.
DEFAULT_BASE_OFFSET_ENU_M = (-2000.0, 3000.0, 15.0)


def base_llh_near(start: Start, offset_enu_m: Sequence[float] = DEFAULT_BASE_OFFSET_ENU_M) -> tuple:
    """(latitude °, longitude °, height m) of the point ``offset_enu_m`` (east, north, up, m)
    from ``start``."""
    L, lam = np.radians(start.lat_deg), np.radians(start.lon_deg)
    r0 = np.asarray(geodetic_to_ecef(L, lam, start.height_m), dtype=np.float64).reshape(3)
    r = r0 + C_e_enu(L, lam).T @ np.asarray(offset_enu_m, dtype=np.float64)
    Lb, lb, hb = ecef_to_geodetic(r)
    return float(np.degrees(Lb)), float(np.degrees(lb)), float(hb)


def modelled_errors(model: ImuErrorModel) -> ImuErrorModel:
    """``model`` without scale factors and misalignments: the biases and noise that the
    17-state filter models (same name)."""
    return replace(
        model,
        gyro_scale_ppm=0.0,
        accel_scale_ppm=0.0,
        gyro_misalignment_rad=0.0,
        accel_misalignment_rad=0.0,
    )


def antenna_truth(
    trajectory: Trajectory, t_gps_s: np.ndarray, lever_arm_m: Sequence[float]
) -> tuple[np.ndarray, np.ndarray]:
    """Antenna position (m) and velocity (m/s), ECEF, at ``t_gps_s`` (GPS s) for the lever arm
    ``lever_arm_m`` (body FRD, m): ``r_ea = r_eb + C_b_e l``, ``v_ea = v_eb + C_b_e (ω_eb_b × l)``.
    """
    lever = np.asarray(lever_arm_m, dtype=np.float64)
    r, v, _, C, w = trajectory.evaluate(np.asarray(t_gps_s, dtype=np.float64))
    r_a = r + np.einsum("nij,j->ni", C, lever)
    v_a = v + np.einsum("nij,nj->ni", C, np.cross(w, lever))
    return r_a, v_a


def _observe(
    nav: NavData,
    trajectory: Trajectory,
    lever_arm_m: Sequence[float],
    config: GnssSimConfig,
    gnss_interval_s: float,
    options: ObservableOptions,
) -> tuple[SimulatedGnss, GnssObservables]:
    """Simulate the GNSS of the antenna, write RINEX to a temporary directory and read it back."""
    t0 = float(trajectory.t_gps_s[0])
    tg = t0 + np.arange(2.0, trajectory.duration_s - 1.0, gnss_interval_s)
    r_a, v_a = antenna_truth(trajectory, tg, lever_arm_m)
    sim = simulate_gnss(nav, tg, r_a, v_a, config)
    with tempfile.TemporaryDirectory() as d:
        obs = read_obs(write_rinex(Path(d) / "sim.obs", sim))
    return sim, build_observables(obs, nav, options)


def _observe_base(
    nav: NavData,
    t_gps_s: np.ndarray,
    r_eb_e: np.ndarray,
    config: GnssSimConfig,
    seed: int,
    options: ObservableOptions,
) -> tuple[SimulatedGnss, GnssObservables]:
    """The static base on the rover's epochs (:func:`tightnav.sim.gnss.base_config`)."""
    sim = simulate_gnss(nav, t_gps_s, r_eb_e, None, base_config(config, seed))
    with tempfile.TemporaryDirectory() as d:
        obs = read_obs(write_rinex(Path(d) / "base.obs", sim, marker_name="BASE"))
    return sim, build_observables(obs, nav, options)


@dataclass(frozen=True, eq=False)
class DriveScenario:
    """A simulated drive with its truth (see the module docstring); build it with
    :func:`mems_drive`."""

    trajectory: Trajectory  #: the truth (body = IMU), nodes at the IMU rate
    imu: ImuData  #: simulated IMU record (increments, FRD)
    model: ImuErrorModel  #: the error model the IMU was simulated with
    nav: NavData  #: broadcast ephemerides used by the simulation (and to process it)
    sim: SimulatedGnss  #: the GNSS simulation with its truth (``sim.config`` its options)
    gobs: GnssObservables  #: observables of the RINEX file written and read back
    options: ObservableOptions  #: the observable options ``gobs`` was built with
    lever_arm_m: tuple[float, float, float]  #: IMU to antenna, body FRD (m)
    spp_options: SppOptions  #: options of :attr:`spp`
    gnss_interval_s: float = 1.0  #: GNSS epoch interval (s)
    base_sim: SimulatedGnss | None = None  #: the static base's simulation (None: no base)
    base_gobs: GnssObservables | None = None  #: the base's observables (RINEX read back)
    base_seed: int = 0  #: seed of the base's noise
    #: files written by :meth:`write_files` (``rover``, ``base``, ``imu``, ``truth``, ``nav``)
    files: Mapping[str, Any] | None = None

    @property
    def base_r_e(self) -> np.ndarray:
        """Base antenna position, ECEF (m); ValueError without a base."""
        if self.base_sim is None:
            raise ValueError("this scenario has no base station (mems_drive(base=True))")
        return self.base_sim.r_ea_e[0].copy()

    def write_files(self, folder: str | Path, truth_rate_hz: float = 10.0) -> DriveScenario:
        """Write the scenario's files to ``folder`` and return the scenario with
        :attr:`files` naming them: ``rover`` (``rover.obs``, RINEX 3), ``base`` (``base.obs``,
        with a base), ``imu`` (``imu.csv``, canonical IMU CSV), ``truth`` (``truth.csv``, the
        IMU trajectory at ``truth_rate_hz`` with attitude), ``nav`` (the navigation files,
        when the scenario was built from the shipped ones)."""
        from ..io.solution import make_provenance, write_solution_csv
        from .imu import write_simulated_imu

        d = Path(folder)
        d.mkdir(parents=True, exist_ok=True)
        files: dict[str, Any] = {"rover": write_rinex(d / "rover.obs", self.sim)}
        if self.base_sim is not None:
            files["base"] = write_rinex(d / "base.obs", self.base_sim, marker_name="BASE")
        files["imu"] = d / "imu.csv"
        write_simulated_imu(files["imu"], self.imu)
        step = 1.0 / truth_rate_hz
        n = int(np.floor(self.trajectory.duration_s / step + 1e-6))
        truth = self.trajectory.resample(step * np.arange(n + 1))
        files["truth"] = d / "truth.csv"
        write_solution_csv(files["truth"], truth.to_solution("truth"), make_provenance("sim"))
        if self.nav.paths:
            files["nav"] = tuple(Path(p) for p in self.nav.paths)
        else:  # navigation data built in memory
            from ..gnss.rinex.nav_writer import write_rinex3_nav

            files["nav"] = (write_rinex3_nav(d / "nav.rnx", self.nav),)
        return replace(self, files=files)

    @property
    def t_start_gps_s(self) -> float:
        """Time of the first trajectory node (GPS seconds)."""
        return float(self.trajectory.t_gps_s[0])

    @cached_property
    def spp(self) -> SppResult:
        """Single point solution of :attr:`gobs` with :attr:`spp_options` (solved on first use;
        compare it with ``sim.r_ea_e``, the antenna truth at the true reception times)."""
        return solve_spp(self.gobs, self.nav, self.spp_options)

    def filter_options(self, method: str = "kf", **overrides: Any) -> Options:
        """The run options (:class:`tightnav.options.Options`) matching this scenario.

        ``gnss``: the scenario's observable options (:attr:`options`); process noise from
        :func:`tightnav.imu.errors.filter_psds` of :attr:`model` (largest axis; scale factors
        and misalignments have no PSD), the initial sigmas :data:`INITIAL_SIGMAS`, the clock
        PSDs :data:`CLOCK_PSDS`, the simulated pseudorange and range-rate sigmas (m, m/s) with
        equal elevation weighting, the lever arm and the robust ``method`` (``kf``, ``iae``,
        ``mls``). ``overrides`` change any option (:meth:`tightnav.options.Options.with_`: a
        name unique in the tree, e.g. ``chi2_gate=10.83``; an unknown name is a
        ConfigError).
        """
        psd = filter_psds(self.model)
        cfg = self.sim.config
        out: dict[str, Any] = {
            name: float(np.max(psd[name]))
            for name in (
                "gyro_noise_psd_rad2ps",
                "accel_noise_psd_m2ps3",
                "gyro_bias_psd_rad2ps3",
                "accel_bias_psd_m2ps5",
            )
        }
        out.update(INITIAL_SIGMAS)
        out.update(CLOCK_PSDS)
        out.update(
            pseudorange_sd_m=float(cfg.pseudorange_sd_m),
            range_rate_sd_mps=float(cfg.doppler_sd_mps),
            elevation_weighting="equal",
            lever_arm_m=tuple(self.lever_arm_m),
            method=method,
        )
        return Options(gnss=self.options).with_(out).with_(overrides)

    def run_options(
        self,
        mode: str = "rtk",
        method: str = "kf",
        differential: str = "none",
        **overrides: Any,
    ) -> Options:
        """The options of a run on the files of :meth:`write_files` (ValueError before):
        :meth:`filter_options` with the rover, navigation, base (and its exact position), IMU
        and truth files, ``output.file`` beside them, ``filter.mode``/``method`` and
        ``gnss.differential`` as given, the elevation weighting of the simulated noise
        (``none`` → ``equal``, ``sin`` → ``sin``, ``rtklib`` → ``sin2``) and the ``[rtk]``
        sigmas of the simulation (code, L1 carrier phase in m, Doppler); ``overrides`` as in
        :meth:`filter_options`. ``filter.elevation_weighting`` follows the noise here (not
        in :meth:`filter_options`)."""
        if self.files is None:
            raise ValueError("run_options: write the files first (DriveScenario.write_files)")
        f, cfg = self.files, self.sim.config
        weighting = {"none": "equal", "sin": "sin", "rtklib": "sin2"}[cfg.noise_elevation_model]
        out: dict[str, Any] = {
            "gnss.obs": f["rover"],
            "gnss.nav": tuple(f["nav"]),
            "imu.file": f["imu"],
            "output.file": Path(f["rover"]).parent / "solution.csv",
            "output.truth": f["truth"],
            "filter.mode": mode,
            "filter.method": method,
            "filter.elevation_weighting": weighting,
            "gnss.differential": differential,
            "rtk.code_sd_m": float(cfg.pseudorange_sd_m),
            "rtk.phase_sd_m": float(cfg.carrier_phase_sd_cycles * C_MPS / F_L1_HZ),
            "rtk.doppler_sd_mps": float(cfg.doppler_sd_mps),
        }
        if "base" in f:
            out["gnss.base_obs"] = f["base"]
            out["gnss.base_position_ecef_m"] = tuple(float(x) for x in self.base_r_e)
        return self.filter_options(method).with_(out).with_(overrides)

    def with_gnss(self, options: ObservableOptions | None = None, **changes: Any) -> DriveScenario:
        """The same trajectory, IMU record and navigation data with the GNSS simulated again
        with ``changes`` to :attr:`sim`'s :class:`~tightnav.sim.gnss.GnssSimConfig` (its field
        names: ``outlier_fraction``, ``clock_jumps``, ``outages``, ``isb_m``, ``seed``,
        ``second_frequency``, …) and read with ``options`` (default: the scenario's; e.g.
        ``iono="iono-free"``). The systems cannot change (the SPP options follow them)."""
        if "systems" in changes and tuple(changes["systems"]) != tuple(self.sim.config.systems):
            raise ValueError("with_gnss: the systems cannot change; build a new mems_drive")
        opt = self.options if options is None else options
        if tuple(opt.systems) != tuple(self.options.systems):
            raise ValueError("with_gnss: the systems cannot change; build a new mems_drive")
        cfg = replace(self.sim.config, **changes)
        sim, gobs = _observe(
            self.nav, self.trajectory, self.lever_arm_m, cfg, self.gnss_interval_s, opt
        )
        spp_options = replace(self.spp_options, observables=opt)
        base_sim, base_gobs = self.base_sim, self.base_gobs
        if base_sim is not None:  # the base again with the new noise levels (its own seed)
            base_sim, base_gobs = _observe_base(
                self.nav, sim.t_gps_s, self.base_r_e, cfg, self.base_seed, opt
            )
        return replace(
            self, sim=sim, gobs=gobs, options=opt, spp_options=spp_options, base_sim=base_sim,
            base_gobs=base_gobs, files=None,
        )  # fmt: skip


def mems_drive(
    segments: Sequence[Segment] = DRIVE_SEGMENTS,
    start: Start = DRIVE_START,
    *,
    imu_model: str | ImuErrorModel = "industrial-mems",
    modelled_errors_only: bool = False,
    rate_hz: float = 100.0,
    lever_arm_m: Sequence[float] = DRIVE_LEVER_ARM_M,
    systems: Sequence[str] = ("G", "E"),
    gnss_interval_s: float = 1.0,
    pseudorange_sd_m: float = 3.0,
    doppler_sd_mps: float = 0.1,
    noise_elevation_model: str = "none",
    carrier_phase: bool = False,
    carrier_phase_sd_cyc: float = 0.01,
    second_frequency: bool = False,
    elevation_mask_deg: float = 10.0,
    slips: Sequence[Slip | tuple] = (),
    slip_rate_per_s: float = 0.0,
    slip_flagged_fraction: float = 0.5,
    base: bool = False,
    base_position_llh: Sequence[float] | None = None,
    base_seed: int | None = None,
    outliers: float = 0.0,
    clock_jumps: Sequence[tuple[float, float]] = (),
    outages: Sequence[Outage | tuple[float, float, int]] = (),
    isb_m: Mapping[str, float] | None = None,
    imu_seed: int = 3,
    gnss_seed: int = 4,
    nav: NavData | Sequence[str | Path] | None = None,
    spp_options: SppOptions | None = None,
) -> DriveScenario:
    """Simulate a drive with an IMU and a GNSS receiver (module docstring).

    Args:
        segments: motion segments (:mod:`tightnav.sim.trajectory`); default the 5-minute
            :data:`DRIVE_SEGMENTS`.
        start: initial position, heading, speed and GPS time (default :data:`DRIVE_START`).
        imu_model: IMU error model or preset name (:data:`tightnav.imu.errors.PRESETS`).
        modelled_errors_only: drop the model's scale factors and misalignments
            (:func:`modelled_errors`).
        rate_hz: IMU rate and trajectory node rate (Hz).
        lever_arm_m: IMU to antenna, body FRD (m).
        systems: GNSS systems simulated and used (``G``, ``E``, …).
        gnss_interval_s: GNSS epoch interval (s); epochs from 2 s after the start to 1 s
            before the end.
        pseudorange_sd_m, doppler_sd_mps: white measurement noise (m, m/s as range rate).
        noise_elevation_model: ``none`` (the same sigma at every elevation), ``sin``,
            ``rtklib``.
        carrier_phase: also simulate carrier phase.
        carrier_phase_sd_cyc: carrier-phase noise (cycles, scaled by the elevation model).
        second_frequency: also GPS L2 / Galileo E5b (code; with ``carrier_phase`` phase and
            Doppler too).
        elevation_mask_deg: the simulated receivers' elevation mask (°).
        slips: cycle slips, :class:`~tightnav.sim.gnss.Slip` or ``(sat, t_gps_s, cycles[,
            flagged[, band]])``.
        slip_rate_per_s, slip_flagged_fraction: random slips per tracked satellite and second,
            and the share of them flagged with LLI.
        base: also simulate a static base receiver (default position
            :data:`DEFAULT_BASE_OFFSET_ENU_M` from ``start``).
        base_position_llh: the base position (latitude °, longitude °, height m); implies
            ``base``.
        base_seed: seed of the base's noise (default ``gnss_seed + 1000``).
        outliers: fraction of pseudoranges with a 20–100 m outlier.
        clock_jumps: receiver clock jumps as ``(t_gps_s, jump_s)`` pairs (absolute GPS s).
        outages: :class:`~tightnav.sim.gnss.Outage` or ``(t_start_gps_s, t_end_gps_s,
            n_visible)``: only the ``n_visible`` highest satellites (0: none) in the window.
        isb_m: inter-system bias per system (m), e.g. ``{"E": 25.0}``.
        imu_seed, gnss_seed: seeds of the IMU and GNSS noise.
        nav: navigation data or the paths of navigation files; default
            :data:`SAMPLE_NAV_PATHS` (the shipped Spirent GPS and Galileo files).
        spp_options: options of :attr:`DriveScenario.spp`; default equal weighting.

    Returns:
        :class:`DriveScenario`.
    """
    if isinstance(nav, NavData):
        nav_data = nav
    else:
        nav_data = read_nav([Path(p) for p in (SAMPLE_NAV_PATHS if nav is None else nav)])
    model = preset(imu_model) if isinstance(imu_model, str) else imu_model
    if modelled_errors_only:
        model = modelled_errors(model)
    lever = tuple(float(x) for x in lever_arm_m)
    if len(lever) != 3:
        raise ValueError("lever_arm_m: expected 3 values (body FRD, m)")
    systems = tuple(systems)
    options = ObservableOptions(systems=systems)

    trajectory = build_trajectory(list(segments), start, rate_hz=rate_hz)
    imu = simulate_imu(trajectory, model, seed=imu_seed, rate_hz=rate_hz)
    config = GnssSimConfig(
        systems=systems,
        pseudorange_sd_m=pseudorange_sd_m,
        doppler_sd_mps=doppler_sd_mps,
        noise_elevation_model=noise_elevation_model,
        carrier_phase=carrier_phase,
        outlier_fraction=outliers,
        clock_jumps=tuple(clock_jumps),
        outages=tuple(outages),
        isb_m=dict(isb_m or {}),
        seed=gnss_seed,
        carrier_phase_sd_cycles=carrier_phase_sd_cyc,
        second_frequency=second_frequency,
        elevation_mask_deg=elevation_mask_deg,
        slips=tuple(slips),
        slip_rate_per_s=slip_rate_per_s,
        slip_flagged_fraction=slip_flagged_fraction,
    )
    sim, gobs = _observe(nav_data, trajectory, lever, config, gnss_interval_s, options)
    base_sim = base_gobs = None
    b_seed = gnss_seed + 1000 if base_seed is None else int(base_seed)
    if base or base_position_llh is not None:
        llh = base_llh_near(start) if base_position_llh is None else tuple(base_position_llh)
        r_b = np.asarray(
            geodetic_to_ecef(np.radians(llh[0]), np.radians(llh[1]), float(llh[2])),
            dtype=np.float64,
        ).reshape(3)
        base_sim, base_gobs = _observe_base(nav_data, sim.t_gps_s, r_b, config, b_seed, options)
    return DriveScenario(
        trajectory=trajectory,
        imu=imu,
        model=model,
        nav=nav_data,
        sim=sim,
        gobs=gobs,
        options=options,
        lever_arm_m=lever,  # type: ignore[arg-type]
        spp_options=spp_options or SppOptions(observables=options, weighting="equal"),
        gnss_interval_s=gnss_interval_s,
        base_sim=base_sim,
        base_gobs=base_gobs,
        base_seed=b_seed,
    )


def with_bounce(
    imu: ImuData, speed_mps: np.ndarray, accel_mps2: float, freq_hz: float = 1.8
) -> ImuData:
    """``imu`` with a vertical specific-force bounce ``accel_mps2 sin(2π freq_hz t)`` on the
    moving samples (faded in over the first 0.3 m/s of ``speed_mps``, one per sample): a
    walking-like step rhythm."""
    a, u = (x.copy() for x in imu.increments())
    t = imu.t_gps_s - imu.t_gps_s[0]
    dt = imu.dt_s
    env = np.clip(speed_mps / 0.3, 0.0, 1.0)
    u[:, 2] += accel_mps2 * np.sin(2.0 * np.pi * freq_hz * (t - 0.5 * dt)) * env * dt
    return ImuData(imu.t_gps_s, dtheta_rad=a, dvel_mps=u, nominal_dt_s=imu.nominal_dt_s)


#: Elevation mask of :func:`rtk_drive` (°): where 0.3 m/sin(el) reaches 3 m.
RTK_DRIVE_MASK_DEG = float(np.degrees(np.arcsin(0.1)))


def rtk_drive(
    duration_s: float = 600.0,
    folder: str | Path | None = None,
    *,
    second_frequency: bool = False,
    outage_s: float = 30.0,
    slip_rate_per_s: float = 1.0 / 1500.0,
    slips: Sequence[Slip | tuple] = (),
    base_position_llh: Sequence[float] | None = None,
    imu_seed: int = 3,
    gnss_seed: int = 4,
    nav: NavData | Sequence[str | Path] | None = None,
    **kw: Any,
) -> DriveScenario:
    """The carrier-phase MEMS drive of the RTK benchmark (``benchmarks/bench_rtk_drive.py``).

    :func:`mems_drive` over ``duration_s`` (whole blocks of :data:`DRIVE_BLOCK`, 300 s) with
    carrier phase of 3 mm at zenith (cycles of L1), code 0.3 m at zenith, both growing as
    1/sin(el) (3 m at the mask :data:`RTK_DRIVE_MASK_DEG`), Doppler 0.05 m/s; random cycle
    slips at ``slip_rate_per_s`` per satellite and frequency (half of them without LLI) and
    ``slips``; one total GNSS outage of ``outage_s`` (0: none) from the middle of the drive
    (the base keeps tracking); a static base :data:`DEFAULT_BASE_OFFSET_ENU_M` from the start
    (or ``base_position_llh``) with its own clock and noise. ``second_frequency``: GPS L2 and
    Galileo E5b too. ``folder``: the files written there (:meth:`DriveScenario.write_files`).
    ``kw``: any other :func:`mems_drive` argument.
    """
    n_blocks = max(1, int(round(duration_s / 300.0)))
    t0 = float(DRIVE_START.t_gps_s)
    mid = t0 + 150.0 * n_blocks
    outages = [(mid, mid + outage_s - 1.0, 0)] if outage_s > 0 else []  # epochs every 1 s
    args: dict[str, Any] = {
        "carrier_phase": True,
        "carrier_phase_sd_cyc": 0.003 * F_L1_HZ / C_MPS,
        "pseudorange_sd_m": 0.3,
        "doppler_sd_mps": 0.05,
        "noise_elevation_model": "sin",
        "elevation_mask_deg": RTK_DRIVE_MASK_DEG,
        "second_frequency": second_frequency,
        "slip_rate_per_s": slip_rate_per_s,
        "slip_flagged_fraction": 0.5,
        "slips": tuple(slips),
        "outages": outages,
        "base": True,
        "base_position_llh": base_position_llh,
        "imu_seed": imu_seed,
        "gnss_seed": gnss_seed,
        "nav": nav,
        "modelled_errors_only": True,
    }
    args.update(kw)
    sc = mems_drive(DRIVE_BLOCK * n_blocks, **args)
    return sc if folder is None else sc.write_files(folder)
