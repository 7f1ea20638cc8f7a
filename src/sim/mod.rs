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
pub use scene::{Prim, Shape};
pub use sensor::{cast_scan, LocalScene, SensorModel};
pub use writer::{write_sequence, write_sequence_with, SequenceInfo, WriteOptions};

use crate::error::{Error, Result};
use scene::{Layout, World};
use trajectory::{EgoTrack, Road, RoadProfile};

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
    /// roadside trees, trucks; gentle curves, 22-30 m/s.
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
            },
            Scenario::Open => Layout {
                ego_lateral: 0.0,
                lanes: Vec::new(),
                clear: 0.0,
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
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            frames: 150,
            scenario: Scenario::City,
            sensor: SensorModel::kitti(),
            threads: 0,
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
        let track = trajectory::drive(&mut rng, &profile, &road, cfg.frames, cfg.sensor.rate_hz);
        let s_end = track.s.last().copied().unwrap_or(0.0);
        let world = scene::build_world(
            cfg.seed,
            cfg.scenario,
            &road,
            &layout,
            -reach,
            s_end + reach,
            duration,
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

    /// World pose of the sensor at `frame`: `(x, y, z, yaw)`.
    fn world_pose(&self, frame: usize) -> (f64, f64, f64, f64) {
        let p = self
            .road
            .offset(self.track.s[frame], self.layout.ego_lateral);
        (p.x, p.y, self.cfg.sensor.mount_height, p.heading)
    }

    /// The sensor pose at `frame` in the sensor frame of frame 0, as the 3x4 row-major
    /// `[R | t]` of a KITTI `poses.txt` line (it maps points of `frame` into frame 0).
    pub fn pose(&self, frame: usize) -> Result<[[f64; 4]; 3]> {
        self.check(frame)?;
        let (x0, y0, _, yaw0) = self.world_pose(0);
        let (x, y, _, yaw) = self.world_pose(frame);
        let (s0, c0) = yaw0.sin_cos();
        let (dx, dy) = (x - x0, y - y0);
        let (tx, ty) = (c0 * dx + s0 * dy, -s0 * dx + c0 * dy);
        let (s, c) = (yaw - yaw0).sin_cos();
        Ok([[c, -s, 0.0, tx], [s, c, 0.0, ty], [0.0, 0.0, 1.0, 0.0]])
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
        Ok(LocalScene {
            prims,
            ground_z: Some(-z),
        })
    }

    /// The scan at `frame`: points `[x, y, z, intensity]` in the sensor frame (KITTI
    /// velodyne convention: x forward, y left, z up), ordered by column then beam.
    pub fn scan(&self, frame: usize) -> Result<Vec<[f32; 4]>> {
        let scene = self.scene(frame)?;
        // "noise" in ASCII: keeps the noise stream apart from the scene streams.
        let noise_seed = rng::hash3(self.cfg.seed, 0x006e_6f69_7365, 0);
        Ok(cast_scan(
            &self.cfg.sensor,
            &scene,
            noise_seed,
            frame as u64,
            self.cfg.threads,
        ))
    }
}
