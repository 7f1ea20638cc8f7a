//! The procedural street: static objects placed along the road (buildings, curbs,
//! poles, trees, parked cars) and the moving agents, built from the primitives of
//! [`super`].

use super::{roadside, stand_on, Agent, Layout, Prim, Shape, Terrain, World};
use crate::rng::SplitMix64;
use crate::sim::trajectory::Road;
use crate::sim::Scenario;

/// Places objects along the road, rejecting any whose footprint would intrude on the
/// paved area (inner sides of tight turns would otherwise grow buildings on the road).
struct Placer<'a> {
    road: &'a Road,
    clear: f64,
    out: Vec<Prim>,
}

impl Placer<'_> {
    /// Adds a group of parts given in the road frame at arc length `s` / offset `lateral`,
    /// all or nothing, and only if every part keeps `margin` metres beyond `clear`.
    fn place(&mut self, s: f64, lateral: f64, yaw_extra: f64, parts: &[Prim], margin: f64) -> bool {
        let placed: Vec<Prim> = on_road(self.road, s, lateral, yaw_extra, parts).collect();
        let need = self.clear + margin;
        for q in &placed {
            let r = q.shape.footprint_radius();
            for pt in q.shape.footprint_points() {
                if self.road.distance(pt[0], pt[1], need + r + 1.0) < need + r {
                    return false;
                }
            }
        }
        self.out.extend(placed);
        true
    }
}

/// `parts`, given in the road frame (x along the road, y to the left), moved into the
/// world at arc length `s`, `lateral` metres left of the centre line, turned by
/// `yaw_extra` beyond the road's heading.
pub(super) fn on_road<'a>(
    road: &Road,
    s: f64,
    lateral: f64,
    yaw_extra: f64,
    parts: &'a [Prim],
) -> impl Iterator<Item = Prim> + 'a {
    let p = road.offset(s, lateral);
    parts.iter().map(move |q| {
        Prim::new(
            q.shape.from_frame([p.x, p.y, 0.0], p.heading + yaw_extra),
            q.albedo,
        )
    })
}

/// An upright box centred at `(cx, cy)`, half extents `hx`, `hy`, from `z0` to `z1`.
pub(super) fn boxp(cx: f64, cy: f64, hx: f64, hy: f64, z0: f64, z1: f64, albedo: f32) -> Prim {
    Prim::new(
        Shape::Box {
            center: [cx, cy],
            yaw: 0.0,
            half: [hx, hy],
            z: [z0, z1],
        },
        albedo,
    )
}

/// A passenger car (body + cabin) or, with `van`, a taller single box; local frame, x forward.
fn car_parts(rng: &mut SplitMix64, van: bool) -> Vec<Prim> {
    let albedo = rng.range(0.25, 0.9) as f32;
    if van {
        let l = rng.range(4.8, 5.6);
        let w = rng.range(1.9, 2.05);
        return vec![boxp(
            0.0,
            0.0,
            l / 2.0,
            w / 2.0,
            0.25,
            rng.range(1.9, 2.4),
            albedo,
        )];
    }
    let l = rng.range(3.8, 4.9);
    let w = rng.range(1.65, 1.9);
    let body_top = rng.range(0.85, 1.05);
    vec![
        boxp(0.0, 0.0, l / 2.0, w / 2.0, 0.22, body_top, albedo),
        // The cabin sits slightly behind the middle and is narrower than the body.
        boxp(
            -0.08 * l,
            0.0,
            0.27 * l,
            0.45 * w,
            body_top,
            body_top + rng.range(0.4, 0.55),
            (albedo * 0.6).max(0.1),
        ),
    ]
}

/// A truck: cab plus trailer.
fn truck_parts(rng: &mut SplitMix64) -> Vec<Prim> {
    let trailer = rng.range(9.0, 13.0);
    let albedo = rng.range(0.4, 0.9) as f32;
    vec![
        boxp(trailer / 2.0 + 1.3, 0.0, 1.1, 1.25, 0.4, 3.0, albedo * 0.8),
        boxp(
            0.0,
            0.0,
            trailer / 2.0,
            1.27,
            0.9,
            rng.range(3.6, 4.0),
            albedo,
        ),
    ]
}

/// A pedestrian: legs/torso cylinder and a head.
fn person_parts(rng: &mut SplitMix64) -> Vec<Prim> {
    let h = rng.range(1.55, 1.9);
    let albedo = rng.range(0.2, 0.6) as f32;
    vec![
        Prim::new(
            Shape::Cylinder {
                center: [0.0, 0.0],
                radius: rng.range(0.18, 0.25),
                z: [0.0, h - 0.25],
            },
            albedo,
        ),
        Prim::new(
            Shape::Sphere {
                center: [0.0, 0.0, h - 0.12],
                radius: 0.12,
            },
            albedo,
        ),
    ]
}

/// A deciduous (trunk + sphere crown) or conifer (trunk + cone) tree.
fn tree_parts(rng: &mut SplitMix64) -> Vec<Prim> {
    let trunk_r = rng.range(0.12, 0.3);
    let trunk_h = rng.range(1.8, 3.2);
    let mut parts = vec![Prim::new(
        Shape::Cylinder {
            center: [0.0, 0.0],
            radius: trunk_r,
            z: [0.0, trunk_h + 0.5],
        },
        rng.range(0.25, 0.45) as f32,
    )];
    let foliage = rng.range(0.12, 0.35) as f32;
    if rng.chance(0.3) {
        let r = rng.range(1.2, 2.5);
        parts.push(Prim::new(
            Shape::Cone {
                center: [0.0, 0.0],
                radius: r,
                z: [trunk_h * 0.6, trunk_h * 0.6 + rng.range(3.0, 7.0)],
            },
            foliage,
        ));
    } else {
        let r = rng.range(1.5, 3.2);
        parts.push(Prim::new(
            Shape::Sphere {
                center: [0.0, 0.0, trunk_h + r * 0.8],
                radius: r,
            },
            foliage,
        ));
    }
    parts
}

/// A street-light or sign pole, sometimes with a small box (sign or lamp head) on top.
fn pole_parts(rng: &mut SplitMix64) -> Vec<Prim> {
    let h = rng.range(3.0, 8.0);
    let mut parts = vec![Prim::new(
        Shape::Cylinder {
            center: [0.0, 0.0],
            radius: rng.range(0.06, 0.14),
            z: [0.0, h],
        },
        rng.range(0.4, 0.7) as f32,
    )];
    if rng.chance(0.4) {
        parts.push(boxp(0.0, 0.0, 0.05, 0.4, h - 0.8, h, 0.9));
    }
    parts
}

/// A long sequence of boxes following the road (curb, barrier, guard rail, noise wall).
#[allow(clippy::too_many_arguments)]
fn strip(
    out: &mut Vec<Prim>,
    road: &Road,
    s0: f64,
    s1: f64,
    piece: f64,
    lateral: f64,
    half_width: f64,
    z: [f64; 2],
    albedo: f32,
) {
    let mut s = s0;
    while s < s1 {
        let len = piece.min(s1 - s);
        let p = road.offset(s + len / 2.0, lateral);
        out.push(Prim::new(
            Shape::Box {
                center: [p.x, p.y],
                yaw: p.heading,
                // A little overlap hides the seams on curves.
                half: [len / 2.0 + 0.05, half_width],
                z,
            },
            albedo,
        ));
        s += len;
    }
}

/// Builds the street around `road` for arc lengths `[s0, s1]` (time-0 positions for
/// agents; agents are spread so that traffic is present for `duration` seconds).
/// With a `terrain`, everything stands on it and road-following strips come in 2 m
/// pieces (their seams step by at most a few centimetres on the grade).
pub(crate) fn build_world(
    seed: u64,
    scenario: Scenario,
    road: &Road,
    layout: &Layout,
    (s0, s1): (f64, f64),
    duration: f64,
    terrain: Option<Terrain>,
) -> World {
    let mut statics = Vec::new();
    let mut agents = Vec::new();
    let piece = if terrain.is_some() { Some(2.0) } else { None };
    match scenario {
        Scenario::Open => {}
        Scenario::City => {
            city_statics(seed, road, layout, s0, s1, piece, &mut statics);
            traffic(seed, layout, s0, s1, duration, false, &mut agents);
            pedestrians(seed, s0, s1, &mut agents);
        }
        Scenario::Highway => {
            highway_statics(seed, road, layout, s0, s1, piece, &mut statics);
            if terrain.is_some() {
                roadside::verge(seed, road, s0, s1, &mut statics);
                roadside::structures(seed, road, s0, s1, &mut statics);
            }
            traffic(seed, layout, s0, s1, duration, true, &mut agents);
        }
    }
    if let Some(t) = &terrain {
        stand_on(&mut statics, t, road);
    }
    World::index(statics, agents, terrain)
}

/// `piece`: strip piece length when set (the realistic ground), else the ideal model's.
#[allow(clippy::too_many_arguments)]
fn city_statics(
    seed: u64,
    road: &Road,
    layout: &Layout,
    s0: f64,
    s1: f64,
    piece: Option<f64>,
    out: &mut Vec<Prim>,
) {
    // Curbs / sidewalks: a 12 cm step from the parking strip edge to the facades.
    for side in [-1.0, 1.0] {
        strip(
            out,
            road,
            s0,
            s1,
            piece.unwrap_or(6.0),
            side * 11.25,
            1.75,
            [0.0, 0.12],
            0.35,
        );
    }
    let mut placer = Placer {
        road,
        clear: layout.clear,
        out: Vec::new(),
    };
    for (k, side) in [-1.0f64, 1.0].into_iter().enumerate() {
        // Buildings: blocks of varying size with gaps (side streets, yards).
        let mut rng = SplitMix64::stream(seed, &format!("city.buildings.{k}"));
        let mut s = s0 + rng.range(0.0, 10.0);
        while s < s1 {
            let len = rng.range(8.0, 35.0);
            let depth = rng.range(8.0, 22.0);
            let setback = if rng.chance(0.7) {
                rng.range(0.0, 1.0)
            } else {
                rng.range(2.0, 8.0)
            };
            let height = rng.range(4.0, 22.0);
            let albedo = rng.range(0.25, 0.75) as f32;
            let lat = side * (13.0 + setback + depth / 2.0);
            let parts = [boxp(0.0, 0.0, len / 2.0, depth / 2.0, 0.0, height, albedo)];
            placer.place(s + len / 2.0, lat, 0.0, &parts, 5.0);
            s += len;
            s += if rng.chance(0.35) {
                rng.range(6.0, 20.0)
            } else {
                rng.range(0.0, 1.5)
            };
        }
        // Poles along the curb.
        let mut rng = SplitMix64::stream(seed, &format!("city.poles.{k}"));
        let mut s = s0 + rng.range(0.0, 20.0);
        while s < s1 {
            let parts = pole_parts(&mut rng);
            placer.place(s, side * 9.9, 0.0, &parts, 2.5);
            s += rng.range(12.0, 40.0);
        }
        // Trees on the sidewalk.
        let mut rng = SplitMix64::stream(seed, &format!("city.trees.{k}"));
        let mut s = s0 + rng.range(0.0, 15.0);
        while s < s1 {
            if rng.chance(0.6) {
                let parts = tree_parts(&mut rng);
                placer.place(s, side * rng.range(11.2, 12.2), 0.0, &parts, 2.5);
            }
            s += rng.range(6.0, 25.0);
        }
        // Parked cars in the parking strip, bumper to bumper with random free slots.
        let mut rng = SplitMix64::stream(seed, &format!("city.parked.{k}"));
        let mut s = s0 + rng.range(0.0, 8.0);
        while s < s1 {
            if rng.chance(0.55) {
                let van = rng.chance(0.15);
                let parts = car_parts(&mut rng, van);
                let yaw = rng.range(-0.04, 0.04)
                    + if rng.chance(0.5) {
                        std::f64::consts::PI
                    } else {
                        0.0
                    };
                placer.place(s, side * rng.range(8.1, 8.4), yaw, &parts, 0.1);
            }
            s += rng.range(5.5, 7.5);
        }
    }
    out.extend(placer.out);
}

#[allow(clippy::too_many_arguments)]
fn highway_statics(
    seed: u64,
    road: &Road,
    layout: &Layout,
    s0: f64,
    s1: f64,
    piece: Option<f64>,
    out: &mut Vec<Prim>,
) {
    // Median barrier and the guard rails on both edges.
    strip(
        out,
        road,
        s0,
        s1,
        piece.unwrap_or(8.0),
        0.0,
        0.3,
        [0.0, 0.9],
        0.45,
    );
    for side in [-1.0, 1.0] {
        strip(
            out,
            road,
            s0,
            s1,
            piece.unwrap_or(8.0),
            side * 13.2,
            0.05,
            [0.45, 0.8],
            0.8,
        );
    }
    let mut placer = Placer {
        road,
        clear: layout.clear,
        out: Vec::new(),
    };
    for (k, side) in [-1.0f64, 1.0].into_iter().enumerate() {
        // Rail posts: what makes guard rails recognisable in a range image.
        let mut s = s0;
        while s < s1 {
            let parts = [Prim::new(
                Shape::Cylinder {
                    center: [0.0, 0.0],
                    radius: 0.07,
                    z: [0.0, 0.75],
                },
                0.6,
            )];
            placer.place(s, side * 13.35, 0.0, &parts, 0.0);
            s += 4.0;
        }
        // Noise walls on some stretches.
        let mut rng = SplitMix64::stream(seed, &format!("highway.walls.{k}"));
        let mut s = s0 + rng.range(0.0, 200.0);
        while s < s1 {
            let len = rng.range(80.0, 300.0);
            strip(
                out,
                road,
                s,
                (s + len).min(s1),
                piece.unwrap_or(8.0),
                side * 16.0,
                0.15,
                [0.0, rng.range(3.0, 5.0)],
                0.5,
            );
            s += len + rng.range(100.0, 400.0);
        }
        // Roadside trees and bushes, denser further out.
        let mut rng = SplitMix64::stream(seed, &format!("highway.trees.{k}"));
        let mut s = s0;
        while s < s1 {
            let parts = tree_parts(&mut rng);
            placer.place(s, side * rng.range(18.0, 45.0), 0.0, &parts, 3.0);
            s += rng.range(4.0, 20.0);
        }
        // Occasional buildings well off the road (farms, warehouses).
        let mut rng = SplitMix64::stream(seed, &format!("highway.buildings.{k}"));
        let mut s = s0 + rng.range(0.0, 150.0);
        while s < s1 {
            let len = rng.range(15.0, 60.0);
            let depth = rng.range(10.0, 30.0);
            let lat = side * (rng.range(30.0, 70.0) + depth / 2.0);
            let parts = [boxp(
                0.0,
                0.0,
                len / 2.0,
                depth / 2.0,
                0.0,
                rng.range(5.0, 14.0),
                rng.range(0.3, 0.7) as f32,
            )];
            placer.place(s, lat, rng.range(-0.3, 0.3), &parts, 10.0);
            s += len + rng.range(60.0, 300.0);
        }
    }
    out.extend(placer.out);
}

/// Traffic: every lane has its own speed shared by all its cars, so cars in a lane never
/// run into each other; the ego lane has no traffic, so nobody runs into the ego car.
fn traffic(
    seed: u64,
    layout: &Layout,
    s0: f64,
    s1: f64,
    duration: f64,
    highway: bool,
    out: &mut Vec<Agent>,
) {
    for (k, &(lateral, vmin, vmax)) in layout.lanes.iter().enumerate() {
        let mut rng = SplitMix64::stream(seed, &format!("traffic.{k}"));
        let speed = rng.range(vmin, vmax);
        // Cover every arc length the lane's cars can reach the ego window from.
        let travel = speed.abs() * duration;
        let (lo, hi) = if speed >= 0.0 {
            (s0 - travel, s1)
        } else {
            (s0, s1 + travel)
        };
        let mut s = lo + rng.range(0.0, 30.0);
        while s < hi {
            let parts = if highway && rng.chance(if lateral.abs() > 9.0 { 0.5 } else { 0.1 }) {
                truck_parts(&mut rng)
            } else {
                let van = rng.chance(0.15);
                car_parts(&mut rng, van)
            };
            out.push(Agent {
                parts,
                lateral,
                s0: s,
                speed,
            });
            s += if highway {
                rng.range(25.0, 120.0)
            } else {
                rng.range(12.0, 60.0)
            };
        }
    }
}

/// Pedestrians walking along both sidewalks.
fn pedestrians(seed: u64, s0: f64, s1: f64, out: &mut Vec<Agent>) {
    let mut rng = SplitMix64::stream(seed, "city.pedestrians");
    let mut s = s0 + rng.range(0.0, 20.0);
    while s < s1 {
        out.push(Agent {
            parts: person_parts(&mut rng),
            lateral: rng.sign() * rng.range(10.3, 11.0),
            s0: s,
            speed: rng.sign() * rng.range(0.8, 1.7),
        });
        s += rng.range(8.0, 40.0);
    }
}
