//! The scan caster: columns in parallel, each walking the grid once and resolving its
//! beams against the footprint intervals (see [`super`]).

use super::*;

/// Casts one scan of `model` into `scene` on the ideal grid ([`Firing::ideal`]) and
/// returns the points `[x, y, z, intensity]` in the sensor frame, ordered by column (the
/// sensor's rotation) then beam top-down. Noise and drop-outs are a pure function of
/// `(seed, frame, ray)`, so the result is the same for every `threads` (0 = all
/// available cores).
pub fn cast_scan(
    model: &SensorModel,
    scene: &LocalScene,
    seed: u64,
    frame: u64,
    threads: usize,
) -> Vec<[f32; 4]> {
    cast_scan_with(model, &Firing::ideal(model), scene, seed, frame, threads)
}

/// [`cast_scan`] with the lasers' angles and the scan's phase given by `firing` (one
/// elevation and azimuth offset per beam of `model`).
pub fn cast_scan_with(
    model: &SensorModel,
    firing: &Firing,
    scene: &LocalScene,
    seed: u64,
    frame: u64,
    threads: usize,
) -> Vec<[f32; 4]> {
    let grid = Grid::build(&scene.prims, model.max_range + CELL);
    let beams: Vec<Beam> = (0..model.beams)
        .map(|k| {
            let e = firing
                .elevation
                .get(k)
                .copied()
                .unwrap_or_else(|| model.elevation(k));
            Beam {
                tan: e.tan(),
                cos: e.cos(),
                sin: e.sin(),
            }
        })
        .collect();
    let threads = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    }
    // More workers than cores only costs spawns; the cap keeps absurd requests harmless.
    .clamp(1, model.columns.min(MAX_THREADS));
    let mut groups = firing.groups();
    if firing.azimuth_offset.len() != model.beams {
        groups = vec![(0.0, (0..model.beams).collect())];
    }
    // Within a group, nearest ground hits first (bottom beams): the crown's centreline
    // search then moves outward a little per beam.
    for (_, ks) in &mut groups {
        ks.sort_by(|&a, &b| beams[a].tan.total_cmp(&beams[b].tan));
    }
    let ctx = Ctx {
        model,
        to_sensor: (firing.tilt != [0.0, 0.0]).then(|| firing.tilt_matrix()),
        firing,
        groups: &groups,
        scene,
        grid: &grid,
        beams: &beams,
        seed,
        frame,
    };
    if threads == 1 {
        return ctx.columns(0, model.columns);
    }
    let chunk = model.columns.div_ceil(threads);
    std::thread::scope(|sc| {
        let handles: Vec<_> = (0..threads)
            .map(|i| {
                let ctx = &ctx;
                let (a, b) = (
                    (i * chunk).min(model.columns),
                    ((i + 1) * chunk).min(model.columns),
                );
                sc.spawn(move || ctx.columns(a, b))
            })
            .collect();
        let mut out = Vec::new();
        for h in handles {
            // A worker can only panic on a bug; surface it rather than return a partial scan.
            match h.join() {
                Ok(part) => out.extend(part),
                Err(e) => std::panic::resume_unwind(e),
            }
        }
        out
    })
}

struct Ctx<'a> {
    model: &'a SensorModel,
    /// The tilt matrix (sensor to level) when the sensor is tilted; points are turned
    /// back by its transpose.
    to_sensor: Option<[[f64; 3]; 3]>,
    firing: &'a Firing,
    groups: &'a [(f64, Vec<usize>)],
    scene: &'a LocalScene,
    grid: &'a Grid,
    beams: &'a [Beam],
    seed: u64,
    frame: u64,
}

impl Ctx<'_> {
    /// Casts columns `a..b`.
    fn columns(&self, a: usize, b: usize) -> Vec<[f32; 4]> {
        let m = self.model;
        let mut out = Vec::with_capacity((b - a) * m.beams);
        let mut stamp = vec![u32::MAX; self.scene.prims.len()];
        let mut cands: Vec<Candidate> = Vec::new();
        let [pitch, roll] = self.firing.tilt;
        let tilted = pitch != 0.0 || roll != 0.0;
        let top = self
            .firing
            .elevation
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let top_tan = if tilted {
            (top + pitch.abs() + roll.abs()).tan()
        } else {
            self.beams
                .iter()
                .map(|b| b.tan)
                .fold(f64::NEG_INFINITY, f64::max)
        };
        let mut column: Vec<Option<[f32; 4]>> = vec![None; m.beams];
        let centre = self.scene.terrain.as_ref().map_or(0, |t| t.centre_index);
        for j in a..b {
            let az = self.firing.firing_azimuth(m, j);
            for (g, (offset, lasers)) in self.groups.iter().enumerate() {
                let (uy, ux) = (az + offset).sin_cos();
                // A tilted sensor's beams reach the level frame higher or lower with the
                // azimuth (first order in the tilt; the points go back exactly).
                let de = roll * uy - pitch * ux;
                let tag = (j * self.groups.len() + g) as u32;
                self.collect(tag, ux, uy, top_tan, &mut stamp, &mut cands);
                let mut hint = centre;
                for &k in lasers {
                    let ray = (j * m.beams + k) as u64;
                    let beam = if tilted {
                        let e = self.firing.elevation[k] + de;
                        Beam {
                            tan: e.tan(),
                            cos: e.cos(),
                            sin: e.sin(),
                        }
                    } else {
                        self.beams[k]
                    };
                    column[k] = self.trace(&beam, ux, uy, &cands, ray, &mut hint);
                }
            }
            out.extend(column.iter_mut().filter_map(Option::take));
        }
        out
    }

    /// The lowest the ground can be at horizontal distance `rho` along `(ux, uy)`.
    fn ground_floor(&self, rho: f64, ux: f64, uy: f64) -> Option<f64> {
        match &self.scene.terrain {
            Some(t) => Some(t.height_floor(rho * ux, rho * uy)),
            None => self.scene.ground_z,
        }
    }

    /// Walks the grid along the column's horizontal ray and gathers the crossed solids,
    /// sorted by entry distance.
    fn collect(
        &self,
        col: u32,
        ux: f64,
        uy: f64,
        top_tan: f64,
        stamp: &mut [u32],
        cands: &mut Vec<Candidate>,
    ) {
        cands.clear();
        let g = self.grid;
        let prims = &self.scene.prims;
        let rho_max = self.model.max_range;
        let mut cx = ((0.0 - g.origin) / CELL).floor() as i64;
        let mut cy = cx;
        let step_x: i64 = if ux >= 0.0 { 1 } else { -1 };
        let step_y: i64 = if uy >= 0.0 { 1 } else { -1 };
        let next_boundary = |c: i64, step: i64| g.origin + (c + i64::from(step > 0)) as f64 * CELL;
        let mut t_x = if ux.abs() < 1e-12 {
            f64::INFINITY
        } else {
            next_boundary(cx, step_x) / ux
        };
        let mut t_y = if uy.abs() < 1e-12 {
            f64::INFINITY
        } else {
            next_boundary(cy, step_y) / uy
        };
        let dt_x = if ux.abs() < 1e-12 {
            f64::INFINITY
        } else {
            CELL / ux.abs()
        };
        let dt_y = if uy.abs() < 1e-12 {
            f64::INFINITY
        } else {
            CELL / uy.abs()
        };
        let mut t_enter = 0.0;
        let mut rho_block = f64::INFINITY;
        let n = g.n as i64;
        while t_enter < rho_max.min(rho_block) && (0..n).contains(&cx) && (0..n).contains(&cy) {
            for &i in g.cell(cx as usize, cy as usize) {
                if stamp[i as usize] == col {
                    continue;
                }
                stamp[i as usize] = col;
                let shape = &prims[i as usize].shape;
                if let Some((rho_in, rho_out, side)) = footprint(shape, ux, uy) {
                    if rho_out < 0.0 || rho_in > rho_max {
                        continue;
                    }
                    let ground = |r: f64| self.ground_floor(r, ux, uy);
                    if blocks_all(shape, rho_in, ground, top_tan) {
                        rho_block = rho_block.min(rho_in);
                    }
                    cands.push(Candidate {
                        rho_in,
                        rho_out,
                        prim: i,
                        side,
                    });
                }
            }
            if t_x < t_y {
                t_enter = t_x;
                t_x += dt_x;
                cx += step_x;
            } else {
                t_enter = t_y;
                t_y += dt_y;
                cy += step_y;
            }
        }
        cands.retain(|c| c.rho_in <= rho_block);
        cands.sort_unstable_by(|a, b| a.rho_in.total_cmp(&b.rho_in).then(a.prim.cmp(&b.prim)));
    }

    /// Resolves one beam against the column's candidates and applies the return model.
    fn trace(
        &self,
        b: &Beam,
        ux: f64,
        uy: f64,
        cands: &[Candidate],
        ray: u64,
        hint: &mut usize,
    ) -> Option<[f32; 4]> {
        let m = self.model;
        let (mut best, mut normal, mut albedo) = (f64::INFINITY, [0.0, 0.0, 1.0], GROUND_ALBEDO);
        if let Some(t) = &self.scene.terrain {
            if let Some((rho, n)) = t.intersect(b.tan, ux, uy, hint) {
                (best, normal) = (rho, n);
            }
        } else if let Some(g) = self.scene.ground_z {
            if b.tan < 0.0 && g < 0.0 {
                best = g / b.tan;
            }
        }
        for c in cands {
            if c.rho_in >= best {
                break;
            }
            let prim = &self.scene.prims[c.prim as usize];
            if let Some((rho, n)) = hit(&prim.shape, c, b, ux, uy) {
                if rho < best {
                    best = rho;
                    normal = n;
                    albedo = f64::from(prim.albedo);
                }
            }
        }
        if !best.is_finite() {
            return None;
        }
        let range = best / b.cos;
        if range > m.max_range || range < m.min_range {
            return None;
        }
        let d = [b.cos * ux, b.cos * uy, b.sin];
        let cos_inc = (normal[0] * d[0] + normal[1] * d[1] + normal[2] * d[2])
            .abs()
            .min(1.0);
        let h0 = hash3(self.seed, self.frame, ray);
        // Drop-outs: a floor rate, more at grazing incidence and on dark far surfaces,
        // which is where real sensors lose returns.
        let grazing = if cos_inc < 0.08 {
            0.6 * (1.0 - cos_inc / 0.08)
        } else {
            0.0
        };
        let weak = if albedo * cos_inc * (1.0 - range / m.max_range).max(0.0) < 0.01 {
            0.3
        } else {
            0.0
        };
        if unit_f64(h0) < m.dropout + grazing + weak {
            return None;
        }
        let noisy = range + m.range_noise * normal_from_bits(hash3(h0, 1, 0), hash3(h0, 2, 0));
        if noisy <= 0.0 {
            return None;
        }
        let inten = albedo * (0.2 + 0.8 * cos_inc) + 0.02 * (unit_f64(hash3(h0, 3, 0)) - 0.5);
        // KITTI stores reflectance in steps of 0.01.
        let inten = (inten.clamp(0.0, 0.99) * 100.0).round() / 100.0;
        let mut p = [noisy * d[0], noisy * d[1], noisy * d[2]];
        if let Some(r) = &self.to_sensor {
            p = [0, 1, 2].map(|i| r[0][i] * p[0] + r[1][i] * p[1] + r[2][i] * p[2]);
        }
        Some([p[0] as f32, p[1] as f32, p[2] as f32, inten as f32])
    }
}
