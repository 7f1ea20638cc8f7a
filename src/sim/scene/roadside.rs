//! The highway's roadside beyond the guard rails: what makes a real motorway recording
//! (KITTI sequence 01) vary along the road although the carriageway, the rails and the
//! barrier look the same for kilometres: a grass verge with hummocks, bushes, signs on
//! posts and now and then an overpass.

use super::street::{boxp, on_road};
use super::{Prim, Shape};
use crate::rng::SplitMix64;
use crate::sim::trajectory::Road;

/// Where the verge starts: just beyond the guard-rail posts (13.35 m).
const VERGE_IN: f64 = 13.8;
/// How far out the verge's relief and bushes are placed.
const VERGE_OUT: f64 = 40.0;

/// Puts `parts` (road frame at arc length `s`, `lateral` metres left, x along the road)
/// into the world.
fn put(out: &mut Vec<Prim>, road: &Road, s: f64, lateral: f64, yaw: f64, parts: &[Prim]) {
    out.extend(on_road(road, s, lateral, yaw, parts));
}

fn sphere(z: f64, radius: f64, albedo: f32) -> Prim {
    Prim::new(
        Shape::Sphere {
            center: [0.0, 0.0, z],
            radius,
        },
        albedo,
    )
}

fn post(x: f64, y: f64, radius: f64, top: f64, albedo: f32) -> Prim {
    Prim::new(
        Shape::Cylinder {
            center: [x, y],
            radius,
            z: [0.0, top],
        },
        albedo,
    )
}

/// The grass verge on both sides, `[s0, s1]`: hummocks (low domes of turf, spheres
/// mostly below the ground: 0.1 .. 0.45 m of relief over 1.5 .. 5 m) everywhere, and a
/// planted shrub belt (clumps of one to three overlapping shrubs 1.4 .. 4.4 m across, or
/// a small conifer, every 0.1 .. 1.6 m along the road, 15 .. 30 m out): what varies along
/// a motorway between the rails and the fields. A thinner verge (bushes every 1 .. 16 m,
/// 0.7 .. 2.2 m across) left kiss-icp's first scans on the rails' and the road's
/// lattice (weights/README.md, "The realistic model").
pub(super) fn verge(seed: u64, road: &Road, s0: f64, s1: f64, out: &mut Vec<Prim>) {
    for (k, side) in [-1.0f64, 1.0].into_iter().enumerate() {
        let mut rng = SplitMix64::stream(seed, &format!("highway.hummocks.{k}"));
        let mut s = s0 + rng.range(0.0, 1.0);
        while s < s1 {
            let relief = rng.range(0.1, 0.45);
            let foot = rng.range(0.75, 2.5);
            // A sphere of radius r, centre r - relief below the ground, is `foot` wide
            // at the ground: r = (foot^2 + relief^2) / (2 relief).
            let r = (foot * foot + relief * relief) / (2.0 * relief);
            let lat = side * rng.range(VERGE_IN + foot, VERGE_OUT);
            let albedo = rng.range(0.15, 0.4) as f32;
            put(out, road, s, lat, 0.0, &[sphere(relief - r, r, albedo)]);
            s += rng.range(0.3, 1.6);
        }
        let mut rng = SplitMix64::stream(seed, &format!("highway.bushes.{k}"));
        let mut s = s0 + rng.range(0.0, 6.0);
        while s < s1 {
            let lat = side * rng.range(VERGE_IN + 1.2, 30.0);
            let albedo = rng.range(0.1, 0.35) as f32;
            let mut parts = Vec::new();
            if rng.chance(0.2) {
                let r = rng.range(0.5, 1.2);
                parts.push(Prim::new(
                    Shape::Cone {
                        center: [0.0, 0.0],
                        radius: r,
                        z: [0.0, rng.range(1.2, 3.0)],
                    },
                    albedo,
                ));
            } else {
                for _ in 0..1 + rng.below(3) {
                    let r = rng.range(0.7, 2.2);
                    let (dx, dy) = (rng.range(-0.8, 0.8), rng.range(-0.6, 0.6));
                    let ball = Shape::Sphere {
                        center: [dx, dy, r * rng.range(0.3, 0.9)],
                        radius: r,
                    };
                    parts.push(Prim::new(ball, albedo));
                }
            }
            // Shrubs stay behind the rails: the clump's reach from its centre.
            let reach = parts
                .iter()
                .map(|q| q.shape.footprint_radius() + 1.0)
                .fold(0.0, f64::max);
            let lat = side * lat.abs().max(VERGE_IN + reach);
            put(out, road, s, lat, rng.range(0.0, 3.1), &parts);
            s += if rng.chance(0.3) {
                rng.range(0.1, 0.3)
            } else {
                rng.range(0.4, 1.6)
            };
        }
    }
}

/// Signs on posts beside the road (distance boards, exits, speed limits) every 150 ..
/// 600 m on each side, and an overpass (a deck across the whole road on piers at the
/// median and beyond the verges) every 400 .. 1500 m.
pub(super) fn structures(seed: u64, road: &Road, s0: f64, s1: f64, out: &mut Vec<Prim>) {
    for (k, side) in [-1.0f64, 1.0].into_iter().enumerate() {
        let mut rng = SplitMix64::stream(seed, &format!("highway.signs.{k}"));
        let mut s = s0 + rng.range(0.0, 300.0);
        while s < s1 {
            let half = rng.range(0.6, 2.2);
            let bottom = rng.range(1.2, 2.5);
            let top = bottom + rng.range(1.0, 2.5);
            let albedo = rng.range(0.5, 0.95) as f32;
            let parts = [
                boxp(0.0, 0.0, 0.04, half, bottom, top, albedo),
                post(0.08, -half * 0.7, 0.06, top, 0.5),
                post(0.08, half * 0.7, 0.06, top, 0.5),
            ];
            put(out, road, s, side * (VERGE_IN + half + 0.3), 0.0, &parts);
            s += rng.range(150.0, 600.0);
        }
    }
    let mut rng = SplitMix64::stream(seed, "highway.overpasses");
    let mut s = s0 + rng.range(0.0, 800.0);
    while s < s1 {
        let depth = rng.range(8.0, 16.0);
        let bottom = rng.range(5.0, 6.5);
        let albedo = rng.range(0.3, 0.6) as f32;
        let pier_x = depth / 2.0 - 1.0;
        let top = bottom + rng.range(1.0, 1.8);
        let mut parts = vec![boxp(0.0, 0.0, depth / 2.0, 60.0, bottom, top, albedo)];
        for y in [-17.5, 0.0, 17.5] {
            for x in [-pier_x, pier_x] {
                parts.push(boxp(x, y, 0.5, 0.5, 0.0, bottom, albedo));
            }
        }
        put(out, road, s, 0.0, 0.0, &parts);
        s += rng.range(400.0, 1500.0);
    }
}
