//! When and where each laser of a scan fires: the ideal grid (every laser of column `j`
//! at the column's centre azimuth, beams at the centres of equal elevation bins), or a
//! calibrated HDL-64-like unit (per-laser elevation and azimuth offsets, fixed per
//! sensor) whose every revolution starts at another phase, with per-firing jitter.

use std::f64::consts::TAU;

use super::SensorModel;
use crate::rng::{hash3, unit_f64, SplitMix64};

/// Lasers that share one azimuth offset fire as a group (a real HDL-64 has a few offset
/// clusters across its two blocks); the caster walks its grid once per group and column.
pub const AZIMUTH_GROUPS: usize = 4;
/// Seed of the simulated sensor unit's calibration table: one unit, like KITTI's car,
/// so every drive uses the same table.
const UNIT_SEED: u64 = 0x4844_4c36_3445; // "HDL64E"
/// Per-laser elevation offsets are within this fraction of a row's height.
const ELEVATION_SPREAD: f64 = 0.25;
/// Per-firing azimuth jitter, fraction of a column (uniform, +-).
const JITTER: f64 = 0.05;
/// The revolution phase advances by this fraction of a column per scan (the golden
/// ratio's: the spin is not locked to the frame clock, so phases never repeat).
const PHASE_STEP: f64 = 0.618_033_988_749_894_9;

/// Per-laser angles and the scan's azimuth phase.
#[derive(Clone, Debug, PartialEq)]
pub struct Firing {
    /// Elevation of each laser (0 = top row), radians.
    pub elevation: Vec<f64>,
    /// Azimuth added to each laser's direction, radians.
    pub azimuth_offset: Vec<f64>,
    /// Azimuth added to every firing of this scan, radians.
    pub phase: f64,
    /// Half-width of the uniform per-firing azimuth jitter, radians (0: none).
    pub jitter: f64,
    /// Seed of the jitter stream (with the frame and column).
    pub jitter_seed: u64,
    /// The sensor's attitude against level, `[pitch, roll]` radians (its frame is
    /// `Ry(pitch) Rx(roll)` of the level frame); `[0, 0]`: level.
    pub tilt: [f64; 2],
}

impl Firing {
    /// The ideal grid of `m`: pixel-centred beams and columns, no phase, no jitter.
    pub fn ideal(m: &SensorModel) -> Self {
        Self {
            elevation: (0..m.beams).map(|k| m.elevation(k)).collect(),
            azimuth_offset: vec![0.0; m.beams],
            phase: 0.0,
            jitter: 0.0,
            jitter_seed: 0,
            tilt: [0.0, 0.0],
        }
    }

    /// A calibrated unit of `m`'s geometry: each laser's elevation within a quarter row of
    /// its bin centre (so the reference projection still puts laser `k` in row `k`),
    /// azimuth offsets of about -3, -1, +1, +3 columns (plus a unit-specific part of up
    /// to 0.3 column) for lasers `k % 4 = 0, 1, 2, 3`; scan `frame` of drive `seed`
    /// starts its revolution at a phase within +-1/2 column, and each firing jitters by
    /// up to 1/20 column.
    pub fn calibrated(m: &SensorModel, seed: u64, frame: u64) -> Self {
        let mut rng = SplitMix64::new(UNIT_SEED);
        let row = (m.fov_up_deg - m.fov_down_deg).to_radians() / m.beams as f64;
        let col = TAU / m.columns as f64;
        let elevation = (0..m.beams)
            .map(|k| m.elevation(k) + row * ELEVATION_SPREAD * (2.0 * rng.f64() - 1.0))
            .collect();
        let groups: Vec<f64> = (0..AZIMUTH_GROUPS)
            .map(|g| col * (2.0 * g as f64 - 3.0 + 0.3 * (2.0 * rng.f64() - 1.0)))
            .collect();
        let azimuth_offset = (0..m.beams).map(|k| groups[k % AZIMUTH_GROUPS]).collect();
        let start = unit_f64(hash3(seed, 0x7068_6173_65, 0)); // "phase"
        let phase = col * ((start + frame as f64 * PHASE_STEP).fract() - 0.5);
        Self {
            elevation,
            azimuth_offset,
            phase,
            jitter: JITTER * col,
            jitter_seed: hash3(seed, 0x6a69_7474_6572, frame), // "jitter"
            tilt: [0.0, 0.0],
        }
    }

    /// Azimuth of firing `j` (the column's azimuth plus phase and jitter), radians.
    pub fn firing_azimuth(&self, m: &SensorModel, j: usize) -> f64 {
        let az = m.azimuth(j) + self.phase;
        if self.jitter == 0.0 {
            az
        } else {
            az + self.jitter * (2.0 * unit_f64(hash3(self.jitter_seed, j as u64, 0)) - 1.0)
        }
    }

    /// `Ry(pitch) Rx(roll)`: turns sensor-frame vectors into the level frame.
    pub fn tilt_matrix(&self) -> [[f64; 3]; 3] {
        tilt_matrix(self.tilt)
    }

    /// Lasers grouped by equal azimuth offset: `(offset, lasers)` in first-seen order.
    pub fn groups(&self) -> Vec<(f64, Vec<usize>)> {
        let mut out: Vec<(f64, Vec<usize>)> = Vec::new();
        for (k, &o) in self.azimuth_offset.iter().enumerate() {
            match out.iter_mut().find(|(v, _)| *v == o) {
                Some((_, ks)) => ks.push(k),
                None => out.push((o, vec![k])),
            }
        }
        out
    }
}

/// `Ry(pitch) Rx(roll)` of `[pitch, roll]`.
pub fn tilt_matrix([pitch, roll]: [f64; 2]) -> [[f64; 3]; 3] {
    let (sp, cp) = pitch.sin_cos();
    let (sr, cr) = roll.sin_cos();
    [
        [cp, sp * sr, sp * cr],
        [0.0, cr, -sr],
        [-sp, cp * sr, cp * cr],
    ]
}
