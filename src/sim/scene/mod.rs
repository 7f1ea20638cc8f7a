//! Scene primitives and the procedural street that is built from them.
//!
//! Every solid is one of four analytic shapes with a vertical axis (box with a yaw,
//! cylinder, sphere, cone): that is all a street needs at LiDAR resolution and it keeps
//! ray casting exact and cheap. Static objects are generated once per sequence along the
//! road; moving agents (cars, pedestrians) are a rigid set of parts that slides along a
//! lane at a constant speed.

use std::collections::HashMap;

use super::sensor::{LocalTerrain, LocalWave};
use super::trajectory::Road;

/// An analytic solid. Coordinates are metres in whatever frame the owner uses (world for
/// the generated street, sensor frame for [`super::cast_scan`]); `z` is up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// A box rotated by `yaw` (radians, counter-clockwise about +z) around its centre.
    Box {
        /// Footprint centre `[x, y]`.
        center: [f64; 2],
        /// Rotation about +z.
        yaw: f64,
        /// Half extents along the box's own x and y axes.
        half: [f64; 2],
        /// Bottom and top `[z0, z1]`.
        z: [f64; 2],
    },
    /// A vertical cylinder with closed caps.
    Cylinder {
        /// Axis position `[x, y]`.
        center: [f64; 2],
        /// Radius.
        radius: f64,
        /// Bottom and top `[z0, z1]`.
        z: [f64; 2],
    },
    /// A sphere.
    Sphere {
        /// Centre `[x, y, z]`.
        center: [f64; 3],
        /// Radius.
        radius: f64,
    },
    /// A vertical cone: a disk of `radius` at `z[0]`, apex at `z[1]` (a conifer crown).
    Cone {
        /// Axis position `[x, y]`.
        center: [f64; 2],
        /// Base radius.
        radius: f64,
        /// Base and apex height `[z0, z1]`, `z1 > z0`.
        z: [f64; 2],
    },
}

impl Shape {
    /// The shape expressed in a frame whose origin is at `origin` and whose x axis is
    /// rotated by `yaw` (so a point `p` maps to `R(-yaw) (p - origin)`).
    pub fn to_frame(&self, origin: [f64; 3], yaw: f64) -> Shape {
        let (s, c) = yaw.sin_cos();
        let xy = |p: [f64; 2]| {
            let (dx, dy) = (p[0] - origin[0], p[1] - origin[1]);
            [c * dx + s * dy, -s * dx + c * dy]
        };
        let zz = |z: [f64; 2]| [z[0] - origin[2], z[1] - origin[2]];
        match *self {
            Shape::Box {
                center,
                yaw: y,
                half,
                z,
            } => Shape::Box {
                center: xy(center),
                yaw: y - yaw,
                half,
                z: zz(z),
            },
            Shape::Cylinder { center, radius, z } => Shape::Cylinder {
                center: xy(center),
                radius,
                z: zz(z),
            },
            Shape::Sphere { center, radius } => {
                let p = xy([center[0], center[1]]);
                Shape::Sphere {
                    center: [p[0], p[1], center[2] - origin[2]],
                    radius,
                }
            }
            Shape::Cone { center, radius, z } => Shape::Cone {
                center: xy(center),
                radius,
                z: zz(z),
            },
        }
    }

    /// The inverse of [`Shape::to_frame`]: a shape given in a local frame placed at
    /// `origin` with heading `yaw`, expressed in the parent frame.
    pub fn from_frame(&self, origin: [f64; 3], yaw: f64) -> Shape {
        let (s, c) = yaw.sin_cos();
        let xy = |p: [f64; 2]| {
            [
                origin[0] + c * p[0] - s * p[1],
                origin[1] + s * p[0] + c * p[1],
            ]
        };
        let zz = |z: [f64; 2]| [z[0] + origin[2], z[1] + origin[2]];
        match *self {
            Shape::Box {
                center,
                yaw: y,
                half,
                z,
            } => Shape::Box {
                center: xy(center),
                yaw: y + yaw,
                half,
                z: zz(z),
            },
            Shape::Cylinder { center, radius, z } => Shape::Cylinder {
                center: xy(center),
                radius,
                z: zz(z),
            },
            Shape::Sphere { center, radius } => {
                let p = xy([center[0], center[1]]);
                Shape::Sphere {
                    center: [p[0], p[1], center[2] + origin[2]],
                    radius,
                }
            }
            Shape::Cone { center, radius, z } => Shape::Cone {
                center: xy(center),
                radius,
                z: zz(z),
            },
        }
    }

    /// Footprint bounds `[x0, y0, x1, y1]`.
    pub fn bounds_xy(&self) -> [f64; 4] {
        match *self {
            Shape::Box {
                center, yaw, half, ..
            } => {
                let (s, c) = yaw.sin_cos();
                let ex = half[0] * c.abs() + half[1] * s.abs();
                let ey = half[0] * s.abs() + half[1] * c.abs();
                [
                    center[0] - ex,
                    center[1] - ey,
                    center[0] + ex,
                    center[1] + ey,
                ]
            }
            Shape::Cylinder { center, radius, .. } | Shape::Cone { center, radius, .. } => [
                center[0] - radius,
                center[1] - radius,
                center[0] + radius,
                center[1] + radius,
            ],
            Shape::Sphere { center, radius } => [
                center[0] - radius,
                center[1] - radius,
                center[0] + radius,
                center[1] + radius,
            ],
        }
    }

    /// Corner points of the footprint (a box's four corners, or a circle's bounding square),
    /// used to keep generated objects off the carriageway.
    fn footprint_points(&self) -> Vec<[f64; 2]> {
        match *self {
            Shape::Box {
                center, yaw, half, ..
            } => {
                let (s, c) = yaw.sin_cos();
                [
                    (-1.0, -1.0),
                    (1.0, -1.0),
                    (1.0, 1.0),
                    (-1.0, 1.0),
                    (0.0, 0.0),
                ]
                .iter()
                .map(|&(a, b)| {
                    let (lx, ly) = (a * half[0], b * half[1]);
                    [center[0] + c * lx - s * ly, center[1] + s * lx + c * ly]
                })
                .collect()
            }
            _ => {
                let b = self.bounds_xy();
                vec![[(b[0] + b[2]) * 0.5, (b[1] + b[3]) * 0.5]]
            }
        }
    }

    /// Radius around the footprint points that the solid may reach (0 for boxes, whose
    /// corners are listed exactly).
    fn footprint_radius(&self) -> f64 {
        match *self {
            Shape::Box { .. } => 0.0,
            Shape::Cylinder { radius, .. }
            | Shape::Cone { radius, .. }
            | Shape::Sphere { radius, .. } => radius,
        }
    }
}

/// A solid with a surface reflectivity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prim {
    /// The geometry.
    pub shape: Shape,
    /// Diffuse reflectivity in `[0, 1]`; the returned intensity scales with it.
    pub albedo: f32,
}

impl Prim {
    /// A primitive with the given albedo.
    pub fn new(shape: Shape, albedo: f32) -> Self {
        Self { shape, albedo }
    }
}

/// Rigid parts moving along a lane at constant speed.
#[derive(Clone, Debug)]
pub(crate) struct Agent {
    /// Parts in the agent's own frame (x forward, z up from the ground).
    pub parts: Vec<Prim>,
    /// Lateral offset of the lane, metres left of the centreline.
    pub lateral: f64,
    /// Arc length at time 0.
    pub s0: f64,
    /// Signed speed along the road, m/s (negative: oncoming).
    pub speed: f64,
}

/// Lateral layout of one scenario's cross-section (metres left of the centreline).
#[derive(Clone, Debug)]
pub(crate) struct Layout {
    /// Lane the ego car drives in.
    pub ego_lateral: f64,
    /// Lanes with traffic in the ego direction (signed speed range each).
    pub lanes: Vec<(f64, f64, f64)>,
    /// Half-width of the paved area no static object may enter.
    pub clear: f64,
    /// Half-width of the crowned carriageway (the realistic ground), 0 for none.
    pub crown_half_width: f64,
}

/// The generated world: static primitives (indexed by a coarse spatial hash), agents and,
/// in the realistic model, the ground they stand on.
#[derive(Clone, Debug)]
pub(crate) struct World {
    pub statics: Vec<Prim>,
    pub agents: Vec<Agent>,
    hash: HashMap<(i32, i32), Vec<u32>>,
    /// The ground (`None`: the plane z = 0).
    pub terrain: Option<Terrain>,
}

/// Cell size of the static-object hash; a query covers the LiDAR's reach in a few cells.
const WORLD_CELL: f64 = 32.0;

impl World {
    fn index(statics: Vec<Prim>, agents: Vec<Agent>, terrain: Option<Terrain>) -> Self {
        let mut hash: HashMap<(i32, i32), Vec<u32>> = HashMap::new();
        for (i, p) in statics.iter().enumerate() {
            let b = p.shape.bounds_xy();
            for cx in (b[0] / WORLD_CELL).floor() as i32..=(b[2] / WORLD_CELL).floor() as i32 {
                for cy in (b[1] / WORLD_CELL).floor() as i32..=(b[3] / WORLD_CELL).floor() as i32 {
                    hash.entry((cx, cy)).or_default().push(i as u32);
                }
            }
        }
        Self {
            statics,
            agents,
            hash,
            terrain,
        }
    }

    /// Ground height at world `(x, y)`, `lateral` metres from the centreline.
    pub fn ground_height(&self, x: f64, y: f64, lateral: f64) -> f64 {
        self.terrain
            .as_ref()
            .map_or(0.0, |t| t.waves_at(x, y) + t.crown(lateral))
    }

    /// Every primitive within `reach` of `(x, y)` at time `t`, in world coordinates.
    pub fn gather(&self, road: &Road, x: f64, y: f64, reach: f64, t: f64, out: &mut Vec<Prim>) {
        let mut seen = vec![false; self.statics.len()];
        let (c0x, c1x) = (
            ((x - reach) / WORLD_CELL).floor() as i32,
            ((x + reach) / WORLD_CELL).floor() as i32,
        );
        let (c0y, c1y) = (
            ((y - reach) / WORLD_CELL).floor() as i32,
            ((y + reach) / WORLD_CELL).floor() as i32,
        );
        for cx in c0x..=c1x {
            for cy in c0y..=c1y {
                if let Some(ids) = self.hash.get(&(cx, cy)) {
                    for &i in ids {
                        let i = i as usize;
                        if !seen[i] {
                            seen[i] = true;
                            out.push(self.statics[i]);
                        }
                    }
                }
            }
        }
        for a in &self.agents {
            let s = a.s0 + a.speed * t;
            let p = road.offset(s, a.lateral);
            if (p.x - x).hypot(p.y - y) > reach + 20.0 {
                continue;
            }
            let yaw = if a.speed < 0.0 {
                p.heading + std::f64::consts::PI
            } else {
                p.heading
            };
            let z = self.ground_height(p.x, p.y, a.lateral);
            for part in &a.parts {
                let shape = part.shape.from_frame([p.x, p.y, z], yaw);
                out.push(Prim::new(sink(shape, z, AGENT_SINK), part.albedo));
            }
        }
    }
}

/// How far below its ground a ground-standing agent part reaches (wheels on bumps).
const AGENT_SINK: f64 = 0.3;
/// How far below its ground a ground-standing static solid reaches: more than the
/// ground can fall under a long facade, so no ray passes under a building.
const STATIC_SINK: f64 = 1.5;

/// `shape` standing on ground of height `ground` (its bottom was at `ground`): its
/// bottom lowered by `depth`, so uneven ground never shows a gap under it.
fn sink(shape: Shape, ground: f64, depth: f64) -> Shape {
    match shape {
        Shape::Box {
            center,
            yaw,
            half,
            z,
        } if z[0] <= ground + 1e-9 => Shape::Box {
            center,
            yaw,
            half,
            z: [z[0] - depth, z[1]],
        },
        Shape::Cylinder { center, radius, z } if z[0] <= ground + 1e-9 => Shape::Cylinder {
            center,
            radius,
            z: [z[0] - depth, z[1]],
        },
        other => other,
    }
}

/// Puts the statics (built on the plane z = 0) on `terrain`: each solid is raised by the
/// ground height at its footprint centre, and ground-standing ones reach below it.
fn stand_on(statics: &mut [Prim], terrain: &Terrain, road: &Road) {
    for p in statics.iter_mut() {
        let b = p.shape.bounds_xy();
        let (cx, cy) = ((b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0);
        let lateral = road.distance(cx, cy, terrain.crown_half_width + 1.0);
        let z = terrain.waves_at(cx, cy) + terrain.crown(lateral);
        p.shape = sink(p.shape.from_frame([0.0, 0.0, z], 0.0), z, STATIC_SINK);
    }
}

/// `terrain` in the sensor frame of a sensor at world `origin` with heading `yaw`, the
/// ego at arc length `s`: the waves turned into the frame, the centreline sampled every
/// 2 m over `reach` both ways.
pub(crate) fn local_terrain(
    terrain: &Terrain,
    road: &Road,
    s: f64,
    origin: [f64; 3],
    yaw: f64,
    reach: f64,
) -> LocalTerrain {
    let (sn, cs) = yaw.sin_cos();
    let waves = terrain
        .waves
        .iter()
        .map(|w| LocalWave {
            k: [w.k[0] * cs + w.k[1] * sn, -w.k[0] * sn + w.k[1] * cs],
            phase: w.phase + w.k[0] * origin[0] + w.k[1] * origin[1],
            amp: w.amp,
        })
        .collect();
    let (mut centreline, mut centre_index) = (Vec::new(), 0);
    if terrain.crown_half_width > 0.0 {
        let n = (reach / 2.0).ceil() as i64;
        centre_index = n as usize;
        centreline = (-n..=n)
            .map(|i| {
                let p = road.at(s + 2.0 * i as f64);
                let (dx, dy) = (p.x - origin[0], p.y - origin[1]);
                [cs * dx + sn * dy, -sn * dx + cs * dy]
            })
            .collect();
    }
    LocalTerrain {
        base: -origin[2],
        waves,
        grade_waves: terrain.grade_waves,
        centreline,
        centre_index,
        crown_half_width: terrain.crown_half_width,
    }
}

mod roadside;
mod street;
mod terrain;
pub(crate) use street::build_world;
pub use terrain::{crown, Terrain, CROWN_SLOPE};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn to_frame_inverts_from_frame() {
        let shapes = [
            Shape::Box {
                center: [3.0, -2.0],
                yaw: 0.3,
                half: [2.0, 1.0],
                z: [0.0, 1.5],
            },
            Shape::Sphere {
                center: [1.0, 2.0, 3.0],
                radius: 1.0,
            },
        ];
        for s in shapes {
            let back = s
                .to_frame([10.0, 5.0, 1.73], 1.1)
                .from_frame([10.0, 5.0, 1.73], 1.1);
            let (a, b) = (s.bounds_xy(), back.bounds_xy());
            for i in 0..4 {
                assert!((a[i] - b[i]).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn box_bounds_cover_rotated_corners() {
        let s = Shape::Box {
            center: [0.0, 0.0],
            yaw: std::f64::consts::FRAC_PI_2,
            half: [2.0, 1.0],
            z: [0.0, 1.0],
        };
        let b = s.bounds_xy();
        assert!((b[2] - 1.0).abs() < 1e-9 && (b[3] - 2.0).abs() < 1e-9);
    }
}
