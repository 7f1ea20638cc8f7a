//! `sensor_msgs/PointCloud2`, the one message this module reads (`write.rs` encodes
//! it), in ROS 2's CDR encoding (XCDR1: a 4-byte encapsulation header, little- or
//! big-endian, primitives aligned to their size from the end of that header) and in
//! ROS 1's (little-endian, packed, a `seq` in the header, strings without their NUL).
//!
//! A small fixed struct, not a general message decoder: the message's layout never
//! changes, so parsing it is a few reads. Every read is bounds-checked; a malformed
//! message is a [`CloudError`] naming what is wrong, never a panic.

use std::fmt;

/// The two serializations of a PointCloud2 found in MCAP files.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    /// ROS 2 CDR (MCAP message encoding `cdr`).
    Cdr,
    /// ROS 1 (MCAP message encoding `ros1`).
    Ros1,
}

/// `sensor_msgs/PointField` datatypes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Datatype {
    /// 1
    Int8,
    /// 2
    Uint8,
    /// 3
    Int16,
    /// 4
    Uint16,
    /// 5
    Int32,
    /// 6
    Uint32,
    /// 7
    Float32,
    /// 8
    Float64,
}

impl Datatype {
    /// The datatype of a `PointField.datatype` code.
    pub fn from_code(code: u8) -> Option<Self> {
        Some(match code {
            1 => Self::Int8,
            2 => Self::Uint8,
            3 => Self::Int16,
            4 => Self::Uint16,
            5 => Self::Int32,
            6 => Self::Uint32,
            7 => Self::Float32,
            8 => Self::Float64,
            _ => return None,
        })
    }

    /// Bytes of one value.
    pub fn size(self) -> usize {
        match self {
            Self::Int8 | Self::Uint8 => 1,
            Self::Int16 | Self::Uint16 => 2,
            Self::Int32 | Self::Uint32 | Self::Float32 => 4,
            Self::Float64 => 8,
        }
    }
}

/// One `sensor_msgs/PointField`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PointField {
    /// Field name (`x`, `intensity`, ...).
    pub name: String,
    /// Byte offset inside a point.
    pub offset: u32,
    /// Raw datatype code (1..=8 are valid).
    pub datatype: u8,
    /// Number of values.
    pub count: u32,
}

/// A parsed PointCloud2; `data` borrows from the message bytes.
#[derive(Clone, Debug)]
pub struct PointCloud2<'a> {
    /// `header.stamp` in nanoseconds; `None` when zero or negative (no stamp).
    pub stamp_ns: Option<u64>,
    /// `header.frame_id`.
    pub frame_id: String,
    /// Rows (1 for an unorganized cloud).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// The fields of a point.
    pub fields: Vec<PointField>,
    /// Byte order of `data`.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// The point bytes.
    pub data: &'a [u8],
}

/// What is wrong with a PointCloud2 message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CloudError {
    /// The message ends before `what` (at byte `at` of `len`).
    Truncated {
        /// The part being read.
        what: &'static str,
        /// Its byte offset.
        at: usize,
        /// The message length.
        len: usize,
    },
    /// A CDR encapsulation header this reader does not take (only plain CDR LE/BE).
    Encapsulation([u8; 2]),
    /// A string that is not UTF-8 or lacks its NUL terminator.
    BadString(&'static str),
    /// x, y or z is not a field of the cloud.
    MissingField(&'static str),
    /// A field's datatype code is not 1..=8, or x/y/z is not FLOAT32/FLOAT64.
    BadDatatype {
        /// Field name.
        field: String,
        /// Its code.
        datatype: u8,
    },
    /// A field extends past `point_step`.
    FieldBeyondStep {
        /// Field name.
        field: String,
        /// Byte where it ends.
        end: u64,
        /// The point step.
        point_step: u32,
    },
    /// `row_step` is smaller than `width * point_step`.
    RowStep {
        /// `row_step`.
        row_step: u32,
        /// `width * point_step`.
        need: u64,
    },
    /// `data` holds fewer bytes than `row_step * height`.
    ShortData {
        /// Bytes present.
        have: usize,
        /// `row_step * height`.
        need: u64,
    },
}

impl fmt::Display for CloudError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Truncated { what, at, len } => write!(
                f,
                "PointCloud2 message ends before its {what} (byte {at} of {len})"
            ),
            Self::Encapsulation(h) => write!(
                f,
                "CDR encapsulation {:02x} {:02x} is not plain CDR (00 00 big-endian, 00 01 little-endian)",
                h[0], h[1]
            ),
            Self::BadString(what) => write!(f, "PointCloud2 {what} is not a valid string"),
            Self::MissingField(name) => write!(
                f,
                "PointCloud2 has no `{name}` field (x, y and z are needed)"
            ),
            Self::BadDatatype { field, datatype } => write!(
                f,
                "PointCloud2 field `{field}` has datatype {datatype}; x, y, z must be FLOAT32 (7) or FLOAT64 (8) and any field 1..=8"
            ),
            Self::FieldBeyondStep { field, end, point_step } => write!(
                f,
                "PointCloud2 field `{field}` ends at byte {end}, beyond point_step {point_step}"
            ),
            Self::RowStep { row_step, need } => write!(
                f,
                "PointCloud2 row_step {row_step} is less than width * point_step = {need}"
            ),
            Self::ShortData { have, need } => write!(
                f,
                "PointCloud2 data has {have} bytes, row_step * height needs {need}"
            ),
        }
    }
}

impl std::error::Error for CloudError {}

/// A bounds-checked cursor over a message body with ROS 2 (aligned) or ROS 1 rules.
struct Cursor<'a> {
    buf: &'a [u8],
    pos: usize,
    /// Where alignment counts from (after the CDR encapsulation header).
    origin: usize,
    big: bool,
    /// CDR: primitives aligned to their size, strings carry a NUL.
    align: bool,
    cdr: bool,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], CloudError> {
        if self.align && n > 1 {
            let rel = self.pos - self.origin;
            self.pos += (n.min(8) - rel % n.min(8)) % n.min(8);
        }
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len());
        let end = end.ok_or(CloudError::Truncated {
            what,
            at: self.pos.min(self.buf.len()),
            len: self.buf.len(),
        })?;
        let s = &self.buf[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn u8(&mut self, what: &'static str) -> Result<u8, CloudError> {
        Ok(self.take(1, what)?[0])
    }

    fn u32(&mut self, what: &'static str) -> Result<u32, CloudError> {
        let b: [u8; 4] = self.take(4, what)?.try_into().unwrap_or_default();
        Ok(if self.big {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        })
    }

    /// A length-prefixed byte run (alignment applies to the length only).
    fn bytes(&mut self, what: &'static str) -> Result<&'a [u8], CloudError> {
        let n = self.u32(what)? as usize;
        let align = std::mem::replace(&mut self.align, false);
        let r = self.take(n, what);
        self.align = align;
        r
    }

    /// A string: CDR counts and stores a trailing NUL, ROS 1 does not.
    fn string(&mut self, what: &'static str) -> Result<String, CloudError> {
        let mut b = self.bytes(what)?;
        if self.cdr {
            b = match b.split_last() {
                Some((0, rest)) => rest,
                _ => return Err(CloudError::BadString(what)),
            };
        }
        std::str::from_utf8(b)
            .map(str::to_owned)
            .map_err(|_| CloudError::BadString(what))
    }
}

impl<'a> PointCloud2<'a> {
    /// Parses a serialized PointCloud2.
    pub fn parse(msg: &'a [u8], encoding: Encoding) -> Result<Self, CloudError> {
        let mut c = match encoding {
            Encoding::Cdr => {
                let h = msg.get(..4).ok_or(CloudError::Truncated {
                    what: "CDR header",
                    at: 0,
                    len: msg.len(),
                })?;
                let big = match (h[0], h[1]) {
                    (0, 0) => true,
                    (0, 1) => false,
                    (a, b) => return Err(CloudError::Encapsulation([a, b])),
                };
                Cursor {
                    buf: msg,
                    pos: 4,
                    origin: 4,
                    big,
                    align: true,
                    cdr: true,
                }
            }
            Encoding::Ros1 => Cursor {
                buf: msg,
                pos: 0,
                origin: 0,
                big: false,
                align: false,
                cdr: false,
            },
        };
        if encoding == Encoding::Ros1 {
            c.u32("header.seq")?;
        }
        let sec = c.u32("header.stamp")?;
        let nsec = c.u32("header.stamp")?;
        // ROS 2's sec is an int32: a negative one is no usable stamp.
        let sec = match encoding {
            Encoding::Cdr => (sec as i32).max(0) as u64,
            Encoding::Ros1 => sec as u64,
        };
        let stamp = sec * 1_000_000_000 + nsec as u64;
        let frame_id = c.string("header.frame_id")?;
        let height = c.u32("height")?;
        let width = c.u32("width")?;
        let n = c.u32("fields")? as usize;
        // Each field takes at least 10 bytes: a count past the message is truncated.
        if n > msg.len() / 10 {
            return Err(CloudError::Truncated {
                what: "fields",
                at: c.pos,
                len: msg.len(),
            });
        }
        let mut fields = Vec::with_capacity(n);
        for _ in 0..n {
            let name = c.string("field name")?;
            let offset = c.u32("field offset")?;
            let datatype = c.u8("field datatype")?;
            let count = c.u32("field count")?;
            fields.push(PointField {
                name,
                offset,
                datatype,
                count,
            });
        }
        let is_bigendian = c.u8("is_bigendian")? != 0;
        let point_step = c.u32("point_step")?;
        let row_step = c.u32("row_step")?;
        let data = c.bytes("data")?;
        Ok(Self {
            stamp_ns: (stamp > 0).then_some(stamp),
            frame_id,
            height,
            width,
            fields,
            is_bigendian,
            point_step,
            row_step,
            data,
        })
    }

    fn field(&self, name: &str) -> Option<&PointField> {
        self.fields.iter().find(|f| f.name == name)
    }

    /// A checked reader for field `f`'s first value.
    fn reader(&self, f: &PointField) -> Result<FieldReader, CloudError> {
        let dt = Datatype::from_code(f.datatype).ok_or_else(|| CloudError::BadDatatype {
            field: f.name.clone(),
            datatype: f.datatype,
        })?;
        let end = f.offset as u64 + dt.size() as u64 * f.count.max(1) as u64;
        if end > self.point_step as u64 {
            return Err(CloudError::FieldBeyondStep {
                field: f.name.clone(),
                end,
                point_step: self.point_step,
            });
        }
        Ok(FieldReader {
            offset: f.offset as usize,
            dt,
            big: self.is_bigendian,
        })
    }

    /// Checks that the cloud can be decoded: x, y, z present as FLOAT32 or FLOAT64,
    /// every field used inside `point_step`, `row_step` at least a row of points and
    /// `data` at least `row_step * height` bytes. [`PointCloud2::points`] checks the
    /// same; this lets a reader refuse a log when it opens it.
    pub fn check(&self) -> Result<(), CloudError> {
        self.layout().map(|_| ())
    }

    fn layout(&self) -> Result<Layout, CloudError> {
        let mut xyz = [None; 3];
        for (k, name) in ["x", "y", "z"].into_iter().enumerate() {
            let f = self.field(name).ok_or(CloudError::MissingField(name))?;
            if !matches!(f.datatype, 7 | 8) {
                return Err(CloudError::BadDatatype {
                    field: f.name.clone(),
                    datatype: f.datatype,
                });
            }
            xyz[k] = Some(self.reader(f)?);
        }
        let intensity = match self.field("intensity").or_else(|| self.field("i")) {
            Some(f) => Some(self.reader(f)?),
            None => None,
        };
        let (h, w) = (self.height as u64, self.width as u64);
        let need_row = w * self.point_step as u64;
        if h * w > 0 && (self.row_step as u64) < need_row {
            return Err(CloudError::RowStep {
                row_step: self.row_step,
                need: need_row,
            });
        }
        // ROS requires whole rows, the last one included.
        let need = if h * w > 0 {
            self.row_step as u64 * h
        } else {
            0
        };
        if (self.data.len() as u64) < need {
            return Err(CloudError::ShortData {
                have: self.data.len(),
                need,
            });
        }
        match xyz {
            [Some(x), Some(y), Some(z)] => Ok(Layout {
                xyz: [x, y, z],
                intensity,
            }),
            _ => Err(CloudError::MissingField("x")),
        }
    }

    /// The points as `(x, y, z, intensity)` f32, row by row; points with a non-finite
    /// coordinate and points at exactly the origin (a driver's "no return") are dropped.
    /// Intensity is the `intensity` field (else `i`) converted to f32, or 0 when absent.
    pub fn points(&self) -> Result<Vec<[f32; 4]>, CloudError> {
        let Layout {
            xyz: [rx, ry, rz],
            intensity,
        } = self.layout()?;
        let f32_le = |r: &FieldReader| r.dt == Datatype::Float32 && !r.big;
        if f32_le(&rx) && f32_le(&ry) && f32_le(&rz) {
            // The common layout (every LiDAR driver's x, y, z FLOAT32, little-endian):
            // the same values without a datatype match per field and point (f32 -> f64
            // is exact, so both paths drop and keep the same points).
            let f = |p: &[u8], o: usize| f32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]]);
            let (ox, oy, oz) = (rx.offset, ry.offset, rz.offset);
            return Ok(self.collect(intensity, |p| {
                [f(p, ox) as f64, f(p, oy) as f64, f(p, oz) as f64]
            }));
        }
        Ok(self.collect(intensity, |p| [rx.read(p), ry.read(p), rz.read(p)]))
    }

    /// Every point row by row through `xyz` (offsets checked by `layout`), dropping
    /// non-finite points and points at the origin.
    fn collect(
        &self,
        intensity: Option<FieldReader>,
        xyz: impl Fn(&[u8]) -> [f64; 3],
    ) -> Vec<[f32; 4]> {
        let (h, w, step) = (
            self.height as usize,
            self.width as usize,
            self.point_step as usize,
        );
        let mut out = Vec::with_capacity(h * w);
        if h * w == 0 {
            return out;
        }
        for r in 0..h {
            let row = &self.data[r * self.row_step as usize..][..w * step];
            for p in row.chunks_exact(step) {
                let [x, y, z] = xyz(p);
                if !(x.is_finite() && y.is_finite() && z.is_finite())
                    || (x == 0.0 && y == 0.0 && z == 0.0)
                {
                    continue;
                }
                let i = intensity.map_or(0.0, |ri| ri.read(p) as f32);
                out.push([x as f32, y as f32, z as f32, i]);
            }
        }
        out
    }
}

/// The checked readers of a cloud's fields.
struct Layout {
    xyz: [FieldReader; 3],
    intensity: Option<FieldReader>,
}

/// One field's first value in a point, at a checked offset.
#[derive(Clone, Copy, Debug)]
struct FieldReader {
    offset: usize,
    dt: Datatype,
    big: bool,
}

impl FieldReader {
    /// The value as f64. `p` is one whole point (`point_step` bytes), and `offset +
    /// size <= point_step` was checked when the reader was made.
    #[inline]
    fn read(&self, p: &[u8]) -> f64 {
        let b = &p[self.offset..];
        macro_rules! get {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if self.big {
                    <$t>::from_be_bytes(a) as f64
                } else {
                    <$t>::from_le_bytes(a) as f64
                }
            }};
        }
        match self.dt {
            Datatype::Int8 => b[0] as i8 as f64,
            Datatype::Uint8 => b[0] as f64,
            Datatype::Int16 => get!(i16, 2),
            Datatype::Uint16 => get!(u16, 2),
            Datatype::Int32 => get!(i32, 4),
            Datatype::Uint32 => get!(u32, 4),
            Datatype::Float32 => get!(f32, 4),
            Datatype::Float64 => get!(f64, 8),
        }
    }
}
