//! A built-in LiDAR simulator: KITTI-like scans of a procedural street, so the product
//! can be tried, tested and trained on without downloading KITTI.
//!
//! A Velodyne HDL-64E-like sensor ([`SensorModel::kitti`]: 64 beams from +3 to -25 deg,
//! 2048 columns, 10 Hz, 1.73 m above the ground) rides on a car that drives along a
//! random road with turns and a smooth speed profile. The street ([`Scenario`]) has
//! buildings with gaps, curbs, poles, trees, parked cars, pedestrians and traffic with
//! its own speeds. Every scan is cast ray by ray with analytic intersections, then
//! Gaussian range noise, drop-outs and an incidence-dependent intensity are applied.
//!
//! Everything is a pure function of [`SimConfig`]: the same seed gives the same bytes on
//! any machine and for any thread count.
//!
//! ```no_run
//! use atppnet::sim::{SimConfig, Simulator, Scenario};
//! let cfg = SimConfig { seed: 7, frames: 20, scenario: Scenario::City, ..SimConfig::default() };
//! let sim = Simulator::new(cfg)?;
//! let points = sim.scan(0)?; // [x, y, z, intensity] in the sensor frame
//! let pose = sim.pose(19)?;  // 3x4 pose of frame 19 in frame 0's sensor frame
//! # let _ = (points, pose);
//! # Ok::<(), atppnet::Error>(())
//! ```

use crate::rng;
mod scene;
mod sensor;
mod trajectory;
mod writer;

use std::fmt;
use std::str::FromStr;

use rng::SplitMix64;
pub use scene::Terrain;
pub use scene::{Prim, Shape};
pub use sensor::{
    cast_scan, cast_scan_with, tilt_matrix, Firing, LocalScene, LocalTerrain, LocalWave,
    SensorModel,
};
pub use writer::{write_sequence, write_sequence_with, SequenceInfo, WriteOptions};

use crate::error::{Error, Result};
use scene::{Layout, World};
use trajectory::{EgoTrack, Road, RoadProfile};

/// Standard deviation of the car's pitch vibration per scan, degrees (a car on a
/// highway pitches by tenths of a degree on its suspension).
pub const PITCH_VIBRATION_DEG: f64 = 0.15;
/// Standard deviation of the car's roll vibration per scan, degrees.
pub const ROLL_VIBRATION_DEG: f64 = 0.08;

/// On the realistic model a highway drive starts on an on-ramp at this speed (m/s)...
/// KISS-ICP's first registrations start from a zero-velocity guess, which at cruise
/// speed (2.3 m per scan) they never recover from (weights/README.md).
pub const HIGHWAY_ENTRY_SPEED: (f64, f64) = (9.0, 11.0);
/// ...and merges accelerating at this rate (m/s^2) up to its cruise speed.
pub const HIGHWAY_ENTRY_ACC: (f64, f64) = (1.3, 1.7);

/// Longest sequence the simulator will generate (10 000 s at 10 Hz): bounds the memory
/// the road and the street take.
pub const MAX_FRAMES: usize = 100_000;

/// Which kind of street the car drives through.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Scenario {
    /// Urban street: two lanes each way, parking, sidewalks, facades with gaps, poles,
    /// trees, pedestrians; turns of 30-90 deg, 4-13 m/s with occasional stops.
    #[default]
    City,
    /// Divided highway: three lanes each way, median barrier, guard rails, noise walls,
    /// roadside trees, trucks; gentle curves, 22-30 m/s. On the realistic model also a
    /// verge with shrubs, signs and overpasses, and the drive merges in from an on-ramp
    /// ([`HIGHWAY_ENTRY_SPEED`]).
    Highway,
    /// Nothing but the flat ground: for calibration and tests.
    Open,
}

impl Scenario {
    /// The scenario's name as the CLI spells it.
    pub fn name(self) -> &'static str {
        match self {
            Scenario::City => "city",
            Scenario::Highway => "highway",
            Scenario::Open => "open",
        }
    }

    fn profile(self) -> RoadProfile {
        match self {
            Scenario::City | Scenario::Open => RoadProfile {
                straight: (40.0, 150.0),
                turn_prob: 0.6,
                turn_deg: (30.0, 90.0),
                radius: (18.0, 35.0),
                max_heading_deg: 90.0,
                speed: (4.0, 13.0),
                stop_prob: 0.1,
                knot_dt: (3.0, 8.0),
                lat_acc: 2.0,
                acc: 1.8,
                dec: 2.5,
            },
            Scenario::Highway => RoadProfile {
                straight: (150.0, 500.0),
                turn_prob: 0.8,
                turn_deg: (5.0, 25.0),
                radius: (400.0, 1200.0),
                max_heading_deg: 45.0,
                speed: (22.0, 30.0),
                stop_prob: 0.0,
                knot_dt: (5.0, 15.0),
                lat_acc: 1.0,
                acc: 1.0,
                dec: 1.5,
            },
        }
    }

    fn layout(self) -> Layout {
        match self {
            // Lanes 3.5 m: ego in the right outer lane next to the parking strip.
            Scenario::City => Layout {
                ego_lateral: -5.25,
                lanes: vec![(-1.75, 6.0, 12.0), (1.75, -13.0, -7.0), (5.25, -12.0, -6.0)],
                clear: 7.0,
                crown_half_width: 9.5,
            },
            // Lanes 3.75 m beside a 1.2 m median; ego in the middle lane.
            Scenario::Highway => Layout {
                ego_lateral: -6.225,
                lanes: vec![
                    (-2.475, 29.0, 36.0),
                    (-9.975, 20.0, 25.0),
                    (2.475, -36.0, -28.0),
                    (6.225, -33.0, -26.0),
                    (9.975, -26.0, -20.0),
                ],
                clear: 12.85,
                crown_half_width: 12.85,
            },
            Scenario::Open => Layout {
                ego_lateral: 0.0,
                lanes: Vec::new(),
                clear: 0.0,
                crown_half_width: 0.0,
            },
        }
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Scenario {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "city" => Ok(Scenario::City),
            "highway" => Ok(Scenario::Highway),
            "open" => Ok(Scenario::Open),
            other => Err(Error::Config(format!(
                "unknown scenario `{other}` (expected city, highway or open)"
            ))),
        }
    }
}

/// How far the simulation departs from an ideal grid and a flat world.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Realism {
    /// The model the demo weights were trained on: every scan fires at the same column
    /// azimuths, beams sit at the centres of equal elevation bins (one point per pixel of
    /// the reference projection) and the ground is the plane `z = -mount_height`.
    Ideal,
    /// An HDL-64-like unit and a real road: per-laser elevation and azimuth offsets
    /// (one calibration table for every drive, [`Firing::calibrated`]), each revolution
    /// at another phase with per-firing jitter, and a ground with a grade, undulations,
    /// roughness and a road crown ([`Terrain`]) on which the street and the car stand.
    /// An odometry can track it (the ideal model's ground rings match best at zero
    /// motion).
    #[default]
    Real,
}

impl Realism {
    /// The name the CLI spells.
    pub fn name(self) -> &'static str {
        match self {
            Realism::Ideal => "ideal",
            Realism::Real => "real",
        }
    }
}

impl FromStr for Realism {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "ideal" => Ok(Realism::Ideal),
            "real" => Ok(Realism::Real),
            other => Err(Error::Config(format!(
                "unknown realism `{other}` (expected ideal or real)"
            ))),
        }
    }
}

/// Everything that determines a simulated sequence.
#[derive(Clone, Debug, PartialEq)]
pub struct SimConfig {
    /// Seed of every random choice (road, street, traffic, speed, noise).
    pub seed: u64,
    /// Number of scans, `1..=MAX_FRAMES`.
    pub frames: usize,
    /// Kind of street.
    pub scenario: Scenario,
    /// The sensor.
    pub sensor: SensorModel,
    /// Worker threads per scan (0 = all available cores); does not change the output.
    pub threads: usize,
    /// Ideal grid and flat ground, or a calibrated sensor on a real road.
    pub realism: Realism,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            frames: 150,
            scenario: Scenario::City,
            sensor: SensorModel::kitti(),
            threads: 0,
            realism: Realism::default(),
        }
    }
}

impl SimConfig {
    /// Checks the frame count and the sensor model.
    pub fn validate(&self) -> Result<()> {
        if self.frames == 0 || self.frames > MAX_FRAMES {
            return Err(Error::Config(format!(
                "frames must be in 1..={MAX_FRAMES}, got {}",
                self.frames
            )));
        }
        self.sensor.validate()
    }
}

/// A generated drive: road, ego motion and street, ready to be scanned frame by frame.
#[derive(Clone, Debug)]
pub struct Simulator {
    cfg: SimConfig,
    road: Road,
    track: EgoTrack,
    world: World,
    layout: Layout,
}

impl Simulator {
    /// Generates the road, the ego trajectory and the street for `cfg`.
    pub fn new(cfg: SimConfig) -> Result<Self> {
        cfg.validate()?;
        let profile = cfg.scenario.profile();
        let layout = cfg.scenario.layout();
        let duration = cfg.frames as f64 / cfg.sensor.rate_hz;
        // The street must cover the sensor's reach behind the start and ahead of the end.
        let reach = cfg.sensor.max_range + 80.0;
        let s_far = trajectory::max_speed(&profile) * duration + reach + 100.0;
        let mut rng = SplitMix64::stream(cfg.seed, "road");
        let road = Road::generate(&mut rng, &profile, -reach - 100.0, s_far);
        let mut rng = SplitMix64::stream(cfg.seed, "ego");
        let launch =
            (cfg.scenario == Scenario::Highway && cfg.realism == Realism::Real).then(|| {
                let mut rng = SplitMix64::stream(cfg.seed, "launch");
                trajectory::Launch {
                    v0: rng.range(HIGHWAY_ENTRY_SPEED.0, HIGHWAY_ENTRY_SPEED.1),
                    acc: rng.range(HIGHWAY_ENTRY_ACC.0, HIGHWAY_ENTRY_ACC.1),
                }
            });
        let track = trajectory::drive(
            &mut rng,
            &profile,
            &road,
            cfg.frames,
            cfg.sensor.rate_hz,
            launch,
        );
        let s_end = track.s.last().copied().unwrap_or(0.0);
        let terrain = (cfg.realism == Realism::Real)
            .then(|| Terrain::generate(cfg.seed, layout.crown_half_width));
        let world = scene::build_world(
            cfg.seed,
            cfg.scenario,
            &road,
            &layout,
            (-reach, s_end + reach),
            duration,
            terrain,
        );
        Ok(Self {
            cfg,
            road,
            track,
            world,
            layout,
        })
    }

    /// The configuration this drive was generated from.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.cfg.frames
    }

    fn check(&self, frame: usize) -> Result<()> {
        if frame >= self.cfg.frames {
            return Err(Error::Input(format!(
                "frame {frame} is out of range (the sequence has {} frames)",
                self.cfg.frames
            )));
        }
        Ok(())
    }

    /// World pose of the sensor at `frame`: `(x, y, z, yaw)`. On a real ground the car
    /// rides its height and tilts with it ([`Simulator::tilt`]).
    fn world_pose(&self, frame: usize) -> (f64, f64, f64, f64) {
        let p = self
            .road
            .offset(self.track.s[frame], self.layout.ego_lateral);
        let ground = self.world.ground_height(p.x, p.y, self.layout.ego_lateral);
        (p.x, p.y, ground + self.cfg.sensor.mount_height, p.heading)
    }

    /// The sensor's `[pitch, roll]` at `frame` (radians, its frame `Ry(pitch) Rx(roll)`
    /// of the level one): the car stands on the grade and the undulations (its wheelbase
    /// rides over the roughness) and the crown, and vibrates (std [`PITCH_VIBRATION_DEG`]
    /// in pitch, [`ROLL_VIBRATION_DEG`] in roll, independent per scan). `[0, 0]` on the ideal ground.
    fn tilt(&self, frame: usize) -> [f64; 2] {
        let Some(t) = &self.world.terrain else {
            return [0.0, 0.0];
        };
        let lat = self.layout.ego_lateral;
        let p = self.road.offset(self.track.s[frame], lat);
        let g = t.attitude_gradient(p.x, p.y);
        let (sn, cs) = p.heading.sin_cos();
        let forward = g[0] * cs + g[1] * sn;
        let left = -g[0] * sn + g[1] * cs + t.crown_slope(lat);
        let h = rng::hash3(self.cfg.seed, 0x76_6962_7261_7465, frame as u64); // "vibrate"
        let t = frame as f64 / self.cfg.sensor.rate_hz;
        let sway = self.cfg.scenario == Scenario::Highway;
        let vib = |a: u64, std_deg: f64| {
            let white = rng::normal_from_bits(rng::hash3(h, a, 0), rng::hash3(h, a, 1));
            let x = if sway {
                body_sway(self.cfg.seed, a, t) + SWAY_WHITE * white
            } else {
                white
            };
            std_deg.to_radians() * x
        };
        [
            -forward.atan() + vib(1, PITCH_VIBRATION_DEG),
            left.atan() + vib(2, ROLL_VIBRATION_DEG),
        ]
    }

    /// The sensor pose at `frame` in the sensor frame of frame 0, as the 3x4 row-major
    /// `[R | t]` of a KITTI `poses.txt` line (it maps points of `frame` into frame 0).
    pub fn pose(&self, frame: usize) -> Result<[[f64; 4]; 3]> {
        self.check(frame)?;
        let (x0, y0, z0, yaw0) = self.world_pose(0);
        let (x, y, z, yaw) = self.world_pose(frame);
        if self.world.terrain.is_some() {
            if frame == 0 {
                // Exactly the identity (R^T R rounds a bit off it).
                return Ok([
                    [1.0, 0.0, 0.0, 0.0],
                    [0.0, 1.0, 0.0, 0.0],
                    [0.0, 0.0, 1.0, 0.0],
                ]);
            }
            let world = |yaw: f64, tilt: [f64; 2]| {
                let (s, c) = yaw.sin_cos();
                let rz = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
                mat_mul(&rz, &tilt_matrix(tilt))
            };
            let r0 = world(yaw0, self.tilt(0));
            let r = world(yaw, self.tilt(frame));
            let rel = mat_mul(&transpose(&r0), &r);
            let d = [x - x0, y - y0, z - z0];
            let t = [0, 1, 2].map(|i| r0[0][i] * d[0] + r0[1][i] * d[1] + r0[2][i] * d[2]);
            return Ok([0, 1, 2].map(|i| [rel[i][0], rel[i][1], rel[i][2], t[i]]));
        }
        let (s0, c0) = yaw0.sin_cos();
        let (dx, dy) = (x - x0, y - y0);
        let (tx, ty) = (c0 * dx + s0 * dy, -s0 * dx + c0 * dy);
        let (s, c) = (yaw - yaw0).sin_cos();
        Ok([[c, -s, 0.0, tx], [s, c, 0.0, ty], [0.0, 0.0, 1.0, z - z0]])
    }

    /// Ego speed at `frame` in m/s.
    pub fn speed(&self, frame: usize) -> Result<f64> {
        self.check(frame)?;
        Ok(self.track.v[frame])
    }

    /// The solids around the sensor at `frame`, in its frame, with the ground plane.
    pub fn scene(&self, frame: usize) -> Result<LocalScene> {
        self.check(frame)?;
        let (x, y, z, yaw) = self.world_pose(frame);
        let t = frame as f64 / self.cfg.sensor.rate_hz;
        let mut world = Vec::new();
        self.world.gather(
            &self.road,
            x,
            y,
            self.cfg.sensor.max_range + 10.0,
            t,
            &mut world,
        );
        let prims = world
            .iter()
            .map(|p| Prim::new(p.shape.to_frame([x, y, z], yaw), p.albedo))
            .collect();
        let terrain = self.world.terrain.as_ref().map(|t| {
            let reach = self.cfg.sensor.max_range + 10.0;
            scene::local_terrain(t, &self.road, self.track.s[frame], [x, y, z], yaw, reach)
        });
        Ok(LocalScene {
            prims,
            ground_z: Some(-z),
            terrain,
        })
    }

    /// The lasers' angles and the revolution's phase at `frame`.
    pub fn firing(&self, frame: usize) -> Result<Firing> {
        self.check(frame)?;
        Ok(match self.cfg.realism {
            Realism::Ideal => Firing::ideal(&self.cfg.sensor),
            Realism::Real => Firing {
                tilt: self.tilt(frame),
                ..Firing::calibrated(&self.cfg.sensor, self.cfg.seed, frame as u64)
            },
        })
    }

    /// The scan at `frame`: points `[x, y, z, intensity]` in the sensor frame (KITTI
    /// velodyne convention: x forward, y left, z up), ordered by column then beam.
    pub fn scan(&self, frame: usize) -> Result<Vec<[f32; 4]>> {
        let scene = self.scene(frame)?;
        // "noise" in ASCII: keeps the noise stream apart from the scene streams.
        let noise_seed = rng::hash3(self.cfg.seed, 0x006e_6f69_7365, 0);
        Ok(cast_scan_with(
            &self.cfg.sensor,
            &self.firing(frame)?,
            &scene,
            noise_seed,
            frame as u64,
            self.cfg.threads,
        ))
    }
}

/// Share of white per-scan noise in the highway's vibration (the rest is [`body_sway`]).
const SWAY_WHITE: f64 = 0.15;
/// Frequencies of the body's pitch and roll modes on its suspension, Hz.
const SWAY_HZ: (f64, f64) = (0.8, 1.6);
/// Sinusoids summed per axis.
const SWAY_MODES: u64 = 3;

/// The car body's slow sway about `axis` at time `t` (unit variance): a few sinusoids
/// at [`SWAY_HZ`] with phases fixed per drive. On the highway the vibration follows it:
/// independent per-scan tilts of 0.2 deg made the ground rings jump by tens of
/// centimetres between scans, which KISS-ICP's first registrations took for motion.
fn body_sway(seed: u64, axis: u64, t: f64) -> f64 {
    let sum: f64 = (0..SWAY_MODES)
        .map(|i| {
            let u = |j: u64| rng::unit_f64(rng::hash3(seed, 0x5151 + axis, 2 * i + j));
            let f = SWAY_HZ.0 + (SWAY_HZ.1 - SWAY_HZ.0) * u(0);
            (std::f64::consts::TAU * (f * t + u(1))).sin()
        })
        .sum();
    sum * (2.0 / SWAY_MODES as f64).sqrt()
}

fn mat_mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|i| [0, 1, 2].map(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

fn transpose(a: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|i| [0, 1, 2].map(|j| a[j][i]))
}
