//! PointCloud2 decoding as a property: random clouds serialized by a test-side encoder
//! (written here from the ROS message layout, not from the decoder) in every layout the
//! reader takes (ROS 2 CDR little- and big-endian, ROS 1; xyz f32 or f64; intensity
//! absent or any datatype; padding fields and gaps; any point_step; padded rows;
//! organized or not; big-endian point data) decode to exactly the points encoded, with
//! non-finite and all-zero points dropped.
#![cfg(feature = "logs")]

use atppnet::robotlog::{Encoding, PointCloud2};
use proptest::prelude::*;

/// A test-side serializer: CDR aligns each primitive to its size from the end of the
/// 4-byte encapsulation header; ROS 1 packs, adds `seq` and drops the strings' NUL.
struct Enc {
    b: Vec<u8>,
    cdr: bool,
    big: bool,
}

impl Enc {
    fn new(cdr: bool, big: bool) -> Self {
        let b = match (cdr, big) {
            (true, true) => vec![0, 0, 0, 0],
            (true, false) => vec![0, 1, 0, 0],
            _ => Vec::new(),
        };
        Self {
            b,
            cdr,
            big: big && cdr,
        }
    }
    fn pad(&mut self, n: usize) {
        if self.cdr {
            while (self.b.len() - 4) % n != 0 {
                self.b.push(0);
            }
        }
    }
    fn u32(&mut self, v: u32) {
        self.pad(4);
        let bytes = if self.big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        };
        self.b.extend_from_slice(&bytes);
    }
    fn u8(&mut self, v: u8) {
        self.b.push(v);
    }
    fn string(&mut self, s: &str) {
        let nul = self.cdr as usize;
        self.u32((s.len() + nul) as u32);
        self.b.extend_from_slice(s.as_bytes());
        if self.cdr {
            self.b.push(0);
        }
    }
}

#[derive(Clone, Debug)]
struct Field {
    name: String,
    datatype: u8,
    offset: u32,
}

fn size(dt: u8) -> u32 {
    [0, 1, 1, 2, 2, 4, 4, 4, 8][dt as usize]
}

/// One value of `dt` stored from `v`, and what it reads back as.
fn store(dt: u8, v: f64, big: bool) -> Vec<u8> {
    macro_rules! b {
        ($x:expr) => {
            if big {
                $x.to_be_bytes().to_vec()
            } else {
                $x.to_le_bytes().to_vec()
            }
        };
    }
    match dt {
        1 => b!(v as i8),
        2 => b!(v as u8),
        3 => b!(v as i16),
        4 => b!(v as u16),
        5 => b!(v as i32),
        6 => b!(v as u32),
        7 => b!(v as f32),
        _ => b!(v),
    }
}

#[derive(Clone, Debug)]
struct Case {
    cdr: bool,
    cdr_big: bool,
    data_big: bool,
    xyz_dt: u8,
    intensity_dt: Option<u8>,
    pads: Vec<u8>,
    gaps: Vec<u32>,
    order: Vec<usize>,
    tail: u32,
    height: u32,
    width: u32,
    row_pad: u32,
    frame: String,
    sec: u32,
    nsec: u32,
    values: Vec<[f64; 4]>,
}

fn special(pick: u8, v: f64) -> f64 {
    match pick {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => 0.0,
        _ => v,
    }
}

fn case() -> impl Strategy<Value = Case> {
    (
        (
            any::<bool>(),
            any::<bool>(),
            any::<bool>(),
            prop::sample::select(vec![7u8, 8]),
        ),
        (
            prop::option::of(1u8..=8),
            prop::collection::vec(1u8..=8, 0..3),
        ),
        (prop::collection::vec(0u32..4, 6), any::<u64>(), 0u32..9),
        (1u32..4, 0u32..7, 0u32..6),
        ("[a-z_/]{0,9}", 0u32..(i32::MAX as u32), 0u32..1_000_000_000),
        prop::collection::vec(
            (
                0u8..12,
                0u8..12,
                0u8..12,
                -80.0f64..80.0,
                -80.0f64..80.0,
                -5.0f64..5.0,
                0.0f64..120.0,
            ),
            18,
        ),
    )
        .prop_map(
            |(
                (cdr, cdr_big, data_big, xyz_dt),
                (intensity_dt, pads),
                (gaps, seed, tail),
                (height, width, row_pad),
                (frame, sec, nsec),
                v,
            )| {
                let n = 3 + intensity_dt.is_some() as usize + pads.len();
                let mut order: Vec<usize> = (0..n).collect();
                // A seeded shuffle: fields in any order in the point.
                let mut s = seed;
                for i in (1..n).rev() {
                    s = s
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    order.swap(i, (s >> 33) as usize % (i + 1));
                }
                let values = v
                    .iter()
                    .map(|&(a, b, c, x, y, z, i)| [special(a, x), special(b, y), special(c, z), i])
                    .collect();
                Case {
                    cdr,
                    cdr_big,
                    data_big,
                    xyz_dt,
                    intensity_dt,
                    pads,
                    gaps,
                    order,
                    tail,
                    height,
                    width,
                    row_pad,
                    frame,
                    sec,
                    nsec,
                    values,
                }
            },
        )
}

/// The serialized message and the points a reader must return.
fn build(c: &Case) -> (Vec<u8>, Vec<[f32; 4]>) {
    let mut fields: Vec<Field> = ["x", "y", "z"]
        .iter()
        .map(|n| Field {
            name: n.to_string(),
            datatype: c.xyz_dt,
            offset: 0,
        })
        .collect();
    if let Some(dt) = c.intensity_dt {
        fields.push(Field {
            name: "intensity".into(),
            datatype: dt,
            offset: 0,
        });
    }
    for (k, &dt) in c.pads.iter().enumerate() {
        fields.push(Field {
            name: format!("pad{k}"),
            datatype: dt,
            offset: 0,
        });
    }
    let mut at = 0;
    for (j, &f) in c.order.iter().enumerate() {
        at += c.gaps[j % c.gaps.len()];
        fields[f].offset = at;
        at += size(fields[f].datatype);
    }
    let step = at + c.tail;
    let n = (c.height * c.width) as usize;
    let row_step = c.width * step + c.row_pad;
    let mut data = vec![0xEEu8; (row_step * c.height) as usize];
    let mut want = Vec::new();
    for p in 0..n {
        let v = c.values[p % c.values.len()];
        let base =
            (p as u32 / c.width.max(1) * row_step + p as u32 % c.width.max(1) * step) as usize;
        for (k, f) in fields.iter().enumerate() {
            let val = if k < 4 { v[k.min(3)] } else { 7.0 };
            let bytes = store(f.datatype, val, c.data_big);
            data[base + f.offset as usize..][..bytes.len()].copy_from_slice(&bytes);
        }
        // What the stored values read back as.
        let xyz: Vec<f64> = (0..3)
            .map(|k| {
                if c.xyz_dt == 7 {
                    v[k] as f32 as f64
                } else {
                    v[k]
                }
            })
            .collect();
        let finite = xyz.iter().all(|x| x.is_finite());
        let zero = xyz.iter().all(|&x| x == 0.0);
        if finite && !zero {
            let i = c.intensity_dt.map_or(0.0, |dt| match dt {
                1 => v[3] as i8 as f32,
                2 => v[3] as u8 as f32,
                3 => v[3] as i16 as f32,
                4 => v[3] as u16 as f32,
                5 => v[3] as i32 as f32,
                6 => v[3] as u32 as f32,
                7 => v[3] as f32,
                _ => v[3] as f32,
            });
            want.push([xyz[0] as f32, xyz[1] as f32, xyz[2] as f32, i]);
        }
    }
    let mut e = Enc::new(c.cdr, c.cdr_big);
    if !c.cdr {
        e.u32(77); // seq
    }
    e.u32(c.sec);
    e.u32(c.nsec);
    e.string(&c.frame);
    e.u32(c.height);
    e.u32(c.width);
    e.u32(fields.len() as u32);
    for f in &fields {
        e.string(&f.name);
        e.u32(f.offset);
        e.u8(f.datatype);
        e.u32(1);
    }
    e.u8(c.data_big as u8);
    e.u32(step);
    e.u32(row_step);
    e.u32(data.len() as u32);
    e.b.extend_from_slice(&data);
    e.u8(0);
    (e.b, want)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]
    #[test]
    fn random_clouds_decode_to_what_was_encoded(c in case()) {
        let (msg, want) = build(&c);
        let enc = if c.cdr { Encoding::Cdr } else { Encoding::Ros1 };
        let cloud = PointCloud2::parse(&msg, enc).unwrap();
        let stamp = c.sec as u64 * 1_000_000_000 + c.nsec as u64;
        prop_assert_eq!(cloud.stamp_ns, (stamp > 0).then_some(stamp));
        prop_assert_eq!(&cloud.frame_id, &c.frame);
        let got = cloud.points().unwrap();
        let bits = |v: &[[f32; 4]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        prop_assert_eq!(bits(&got), bits(&want));
        // Every cut of the message is an error, never a panic.
        for cut in [0, 3, 4, 9, msg.len() / 2, msg.len().saturating_sub(2)] {
            let _ = PointCloud2::parse(&msg[..cut.min(msg.len())], enc).and_then(|c| c.points());
        }
    }
}
