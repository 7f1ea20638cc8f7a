//! [`Odometry`]: KISS-ICP's pipeline over a stream of scans. Per scan: crop to
//! `(min_range, max_range)`; downsample at half a voxel (the points the map gets) and
//! that again at 1.5 voxels (the points registered); predict the pose at constant
//! velocity; register with pairs within 3 sigma and kernel scale sigma (the adaptive
//! threshold); update the threshold with the model deviation, the map with the
//! half-voxel points at the new pose, and the velocity. No deskewing: range images
//! carry no per-point time.

use super::registration::{align, check_not_planar, IcpSettings};
use super::se3::Pose;
use super::threshold::AdaptiveThreshold;
use super::voxel_map::{downsample, VoxelMap};
use crate::error::{Error, Result};

/// The odometry's parameters (KISS-ICP's defaults where it has one).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometryConfig {
    /// Points at this range or farther are dropped, and map voxels this far from the
    /// pose are removed (metres).
    pub max_range: f64,
    /// Points at this range or nearer are dropped (metres; KISS-ICP: 0).
    pub min_range: f64,
    /// Voxel edge in metres (KISS-ICP: `max_range / 100`).
    pub voxel_size: f64,
    /// Most points a map voxel keeps (KISS-ICP: 20).
    pub max_points_per_voxel: usize,
    /// The correspondence threshold before any motion was seen (KISS-ICP: 2 m).
    pub initial_threshold: f64,
    /// Model deviations at most this large do not update the threshold (KISS-ICP: 0.1 m).
    pub min_motion: f64,
    /// Most Gauss-Newton steps per scan (KISS-ICP: 500).
    pub max_iterations: usize,
    /// Convergence: a step's 6-vector shorter than this (KISS-ICP: 1e-4).
    pub convergence: f64,
    /// Worker threads (0: all cores). Results do not depend on it.
    pub threads: usize,
    /// A scan whose registration does not converge, or a degenerate scene (a flat floor),
    /// is an error (true, the default); false returns what ICP reached, as KISS-ICP does.
    pub strict: bool,
}

impl OdometryConfig {
    /// KISS-ICP's defaults for a sensor of `max_range` metres (voxel `max_range / 100`).
    pub fn for_max_range(max_range: f64) -> Self {
        OdometryConfig {
            max_range,
            min_range: 0.0,
            voxel_size: max_range / 100.0,
            max_points_per_voxel: 20,
            initial_threshold: 2.0,
            min_motion: 0.1,
            max_iterations: 500,
            convergence: 1e-4,
            threads: 0,
            strict: true,
        }
    }

    /// For the sensor of a model or dataset (its `MAX_RANGE`).
    pub fn for_sensor(sensor: &crate::SensorConfig) -> Self {
        Self::for_max_range(sensor.max_range as f64)
    }

    /// Checks that every value is usable; the error names the field.
    pub fn validate(&self) -> Result<()> {
        let pos = |name: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(Error::Config(format!(
                    "odometry {name} must be a positive number, got {v}"
                )))
            }
        };
        pos("max_range", self.max_range)?;
        pos("voxel_size", self.voxel_size)?;
        pos("initial_threshold", self.initial_threshold)?;
        pos("convergence", self.convergence)?;
        if !(self.min_range >= 0.0 && self.min_range < self.max_range) {
            return Err(Error::Config(format!(
                "odometry min_range must be in [0, max_range = {}), got {}",
                self.max_range, self.min_range
            )));
        }
        if self.max_points_per_voxel == 0 || self.max_iterations == 0 {
            return Err(Error::Config(
                "odometry max_points_per_voxel and max_iterations must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// The odometry's state: the local map, the threshold, the last pose and velocity.
/// `Clone` it to branch (a window registers two futures from one past).
#[derive(Clone, Debug)]
pub struct Odometry {
    cfg: OdometryConfig,
    map: VoxelMap,
    threshold: AdaptiveThreshold,
    last_pose: Pose,
    last_delta: Pose,
    frames: usize,
}

impl Odometry {
    /// A fresh odometry (the first scan registered is the origin).
    pub fn new(cfg: OdometryConfig) -> Result<Self> {
        cfg.validate()?;
        Ok(Odometry {
            cfg,
            map: VoxelMap::new(cfg.voxel_size, cfg.max_range, cfg.max_points_per_voxel),
            threshold: AdaptiveThreshold::new(cfg.initial_threshold, cfg.min_motion, cfg.max_range),
            last_pose: Pose::IDENTITY,
            last_delta: Pose::IDENTITY,
            frames: 0,
        })
    }

    /// Its parameters.
    pub fn config(&self) -> &OdometryConfig {
        &self.cfg
    }

    /// Scans registered so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The pose of the last scan registered (identity before the first).
    pub fn pose(&self) -> Pose {
        self.last_pose
    }

    /// Registers one scan (sensor frame, metres) and returns its pose relative to the
    /// first scan. Points that are not finite are ignored. An error, with the state
    /// unchanged, when no point is left after cropping or the registration does not
    /// converge (see [`super::registration::align`]).
    pub fn register(&mut self, points: &[[f32; 3]]) -> Result<Pose> {
        let pts: Vec<[f64; 3]> = points
            .iter()
            .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
            .collect();
        self.register_f64(&pts)
    }

    /// [`Odometry::register`] for f64 points.
    pub fn register_f64(&mut self, points: &[[f64; 3]]) -> Result<Pose> {
        let (lo, hi) = (self.cfg.min_range, self.cfg.max_range);
        let cropped: Vec<[f64; 3]> = points
            .iter()
            .copied()
            .filter(|p| {
                let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                r.is_finite() && r > lo && r < hi
            })
            .collect();
        if cropped.is_empty() {
            return Err(Error::Odometry(format!(
                "scan {}: no point between {lo} and {hi} m ({} points given)",
                self.frames,
                points.len()
            )));
        }
        let v = self.cfg.voxel_size;
        let for_map = downsample(&cropped, 0.5 * v);
        let source = downsample(&for_map, 1.5 * v);
        if self.cfg.strict {
            check_not_planar(&source, v).map_err(|e| self.at_scan(e))?;
        }
        let sigma = self.threshold.sigma();
        let guess = self.last_pose.compose(&self.last_delta);
        let settings = IcpSettings {
            max_iterations: self.cfg.max_iterations,
            convergence: self.cfg.convergence,
            threads: self.threads(),
            strict: self.cfg.strict,
        };
        let aligned = align(&source, &self.map, &guess, 3.0 * sigma, sigma, &settings)
            .map_err(|e| self.at_scan(e))?;
        // Back onto SO(3) (see `Pose::orthonormalized`: the transpose is the inverse).
        let pose = aligned.pose.orthonormalized();
        self.threshold.update(&guess.inverse().compose(&pose));
        let world: Vec<[f64; 3]> = for_map.iter().map(|&p| pose.apply(p)).collect();
        self.map.update(&world, pose.t);
        self.last_delta = self.last_pose.inverse().compose(&pose).orthonormalized();
        self.last_pose = pose;
        self.frames += 1;
        Ok(pose)
    }

    /// Skips a scan that cannot be registered: the pose moves on at constant velocity,
    /// the map and threshold stay as they are. Returns the new pose.
    pub fn coast(&mut self) -> Pose {
        self.last_pose = self.last_pose.compose(&self.last_delta).orthonormalized();
        self.frames += 1;
        self.last_pose
    }

    /// An odometry error with the scan's number in front.
    fn at_scan(&self, e: Error) -> Error {
        match e {
            Error::Odometry(m) => Error::Odometry(format!("scan {}: {m}", self.frames)),
            e => e,
        }
    }

    fn threads(&self) -> usize {
        match self.cfg.threads {
            0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
            n => n,
        }
    }
}
