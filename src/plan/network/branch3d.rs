//! The 3D branch (spec: "3D branch") on the last level's `[B, C, M, h, w]` view.

use super::{src, whole};
use crate::model::params::{Branch3dW, ConvW};
use crate::plan::graph::{Graph, TensorId};
use crate::plan::ops::{self, Act, ConvGeom};

/// A single-source conv between whole tensors of `vin` / `vout` elements per channel
/// (frames are samples: the channel counts come from `w`).
#[allow(clippy::too_many_arguments)]
fn conv_volumes(
    g: &mut Graph,
    x: TensorId,
    vin: usize,
    y: TensorId,
    vout: usize,
    w: &ConvW,
    geom: ConvGeom,
    act: Act,
) {
    ops::conv(
        g,
        src(whole(x, w.cin * vin), w.cin),
        None,
        whole(y, w.cout * vout),
        w,
        geom,
        act,
    );
}

/// The 3D branch: `E` `[B, M, C, h, w]` read as `[B, C, M, h, w]`; returns T3, whose
/// `[B, C, M, h, w]` memory is read back as `[B*M, C, h, w]`.
#[allow(clippy::too_many_arguments)]
pub fn branch3d(
    g: &mut Graph,
    br: &Branch3dW,
    e: TensorId,
    b: usize,
    m: usize,
    c: usize,
    h: usize,
    w: usize,
) -> TensorId {
    let vol = m * h * w;
    match br {
        Branch3dW::Folded(cw) => {
            // A 1x1x1 conv on [B, C, M*h*w]: a 1x1 2D conv on an (M*h) x w image.
            let t3 = g.tensor(b * c * vol, "branch3d");
            conv_volumes(
                g,
                e,
                vol,
                t3,
                vol,
                cw,
                ConvGeom::same2d(b, m * h, w, 0, false),
                Act::None,
            );
            t3
        }
        Branch3dW::General {
            input,
            down,
            up,
            output,
        } => {
            let geom1 = |t: usize, hh: usize, ww: usize| ConvGeom {
                frames: b,
                input: (t, hh, ww),
                stride: (1, 1, 1),
                pad: (0, 0, 0),
                dil: (1, 1),
                circular: false,
            };
            let geom3 = |t: usize, hh: usize, ww: usize| ConvGeom {
                frames: b,
                input: (t, hh, ww),
                stride: (1, 1, 1),
                pad: (1, 1, 1),
                dil: (1, 1),
                circular: true,
            };
            let (mut t, mut hh, mut ww) = (m, h, w);
            let mut x = g.tensor(b * input.cout * vol, "3d.input");
            conv_volumes(g, e, vol, x, vol, input, geom1(t, hh, ww), Act::None);
            for (k, d) in down.iter().enumerate() {
                let v = t * hh * ww;
                let y = g.tensor(b * d.conv0.cout * v, format!("3d.down{k}.conv0"));
                conv_volumes(g, x, v, y, v, &d.conv0, geom3(t, hh, ww), Act::Leaky);
                let geom = ConvGeom::down(b, (t, hh, ww));
                let (t2, h2, w2) = geom.output(&d.conv1);
                let v2 = t2 * h2 * w2;
                let z = g.tensor(b * d.conv1.cout * v2, format!("3d.down{k}.conv1"));
                conv_volumes(g, y, v, z, v2, &d.conv1, geom, Act::Leaky);
                x = z;
                (t, hh, ww) = (t2, h2, w2);
            }
            for (k, u) in up.iter().enumerate() {
                let v = t * hh * ww;
                let (t2, h2, w2) = (t + u.convt.kt - 1, hh * 2, ww * 4);
                let v2 = t2 * h2 * w2;
                let y = g.tensor(b * u.convt.cout * v2, format!("3d.up{k}.convt"));
                ops::convt(
                    g,
                    whole(x, u.convt.cin * v),
                    whole(y, u.convt.cout * v2),
                    &u.convt,
                    b,
                    (t, hh, ww),
                    Act::Leaky,
                );
                let z = g.tensor(b * u.conv1.cout * v2, format!("3d.up{k}.conv1"));
                conv_volumes(g, y, v2, z, v2, &u.conv1, geom3(t2, h2, w2), Act::Leaky);
                x = z;
                (t, hh, ww) = (t2, h2, w2);
            }
            let t3 = g.tensor(b * c * vol, "branch3d");
            conv_volumes(g, x, vol, t3, vol, output, geom1(t, hh, ww), Act::None);
            t3
        }
    }
}
