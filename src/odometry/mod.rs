//! LiDAR odometry the way KISS-ICP (Vizzo et al., RA-L 2023) does it, written from its
//! paper and C++ core: a voxel-hash local map ([`voxel_map`]), a constant-velocity
//! guess, an adaptive correspondence threshold ([`threshold`]), point-to-point
//! Gauss-Newton ICP with a Geman-McClure kernel ([`registration`]), poses in f64
//! ([`Pose`]), no deskewing. [`Odometry`] is the state over a stream of scans; it is
//! `Clone`, so one past can branch into two futures, and deterministic (same input,
//! same bits, whatever the number of threads).
//!
//! ```
//! use atppnet::odometry::{Odometry, OdometryConfig};
//! let mut odo = Odometry::new(OdometryConfig::for_max_range(50.0))?;
//! # let scan: Vec<[f32; 3]> = vec![[1.0, 2.0, 0.5]; 1];
//! let pose = odo.register(&scan)?; // the first scan is the origin
//! assert_eq!(pose, atppnet::odometry::Pose::IDENTITY);
//! # Ok::<(), atppnet::Error>(())
//! ```

pub mod metrics;
mod pipeline;
pub mod poses;
pub mod registration;
mod se3;
mod source;
pub mod threshold;
pub mod voxel_map;

pub use metrics::{pose_error_xy, trajectory_errors, MedianMean, TrajectoryErrors};
pub use pipeline::{Odometry, OdometryConfig};
pub use poses::{
    camera_to_lidar, poses_beside_scans, read_calib_tr, read_kitti_poses, read_lidar_poses,
    write_kitti_poses,
};
pub use se3::Pose;
pub use source::{odometry_over_scans, SourceOdometry};
