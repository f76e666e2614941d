//! From the decoded planes to RGB: libjpeg-turbo's chroma upsampling (`jdsample.c`: the triangle
//! filter, "fancy upsampling", its default; plain replication where a chroma row is two samples or
//! fewer, as it does there) and its YCbCr → RGB conversion (`jdcolor.c`: 16-bit fixed point, rounded
//! as its tables are).

/// A decoded plane: `width` samples a row (the component's own, before padding), `height` rows,
/// `stride` bytes apart (its blocks' padded width).
pub(super) struct Plane<'a> {
    pub data: &'a [u8],
    pub stride: usize,
    pub width: usize,
    pub height: usize,
}

impl Plane<'_> {
    fn row(&self, y: usize) -> &[u8] {
        &self.data[y * self.stride..y * self.stride + self.stride]
    }
}

/// How the chroma planes are sampled against luma: each chroma sample covers `h` × `v` luma samples
/// (1 or 2 each).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(super) struct Sampling {
    pub h: usize,
    pub v: usize,
}

/// The RGB image (`width` × `height`, 3 bytes a pixel) of a luma plane and two chroma planes.
#[inline(always)]
pub(super) fn ycbcr_to_rgb(
    luma: &Plane,
    chroma: [&Plane; 2],
    sampling: Sampling,
    width: usize,
    height: usize,
    rgb: &mut [u8],
) {
    let mut cb = vec![0u8; width + 2];
    let mut cr = vec![0u8; width + 2];
    // libjpeg filters only rows of more than two samples; narrower ones are replicated (and then not
    // filtered vertically either).
    let fancy = sampling.h == 1 || chroma[0].width > 2;
    let mut sums = vec![0u16; chroma[0].stride];
    for y in 0..height {
        for (plane, out) in chroma.iter().zip([&mut cb, &mut cr]) {
            upsample_row(plane, sampling, fancy, y, &mut sums, &mut out[..]);
        }
        let out = &mut rgb[y * width * 3..(y + 1) * width * 3];
        convert_row(&luma.row(y)[..width], &cb[..width], &cr[..width], out);
    }
}

/// The chroma row of output row `y`, `out.len()` samples wide or more.
#[inline(always)]
fn upsample_row(
    plane: &Plane,
    sampling: Sampling,
    fancy: bool,
    y: usize,
    sums: &mut [u16],
    out: &mut [u8],
) {
    let width = plane.width;
    let out_len = out.len().min(width * sampling.h);
    let out = &mut out[..out_len];
    let near_y = y / sampling.v;
    if !fancy || (sampling.h == 1 && sampling.v == 1) {
        let near = plane.row(near_y);
        if sampling.h == 1 {
            out.copy_from_slice(&near[..out_len]);
        } else {
            for (pair, &s) in out.chunks_mut(2).zip(near) {
                pair.fill(s);
            }
        }
        return;
    }
    if sampling.v == 1 {
        // h2v1: 3/4 of the nearer sample and 1/4 of the further one, biased 1 then 2.
        let row = &plane.row(near_y)[..width];
        for (x, pair) in out.chunks_mut(2).enumerate() {
            let this = u16::from(row[x]) * 3;
            let left = u16::from(row[x.saturating_sub(1)]);
            let right = u16::from(row[(x + 1).min(width - 1)]);
            pair[0] = ((this + left + 1) >> 2) as u8;
            if let Some(o) = pair.get_mut(1) {
                *o = ((this + right + 2) >> 2) as u8;
            }
        }
        return;
    }
    // The other chroma row this output row leans on: the one above for an upper output row, below for
    // a lower one; past the first or last row of the plane, that row itself (libjpeg's context rows).
    let upper = y.is_multiple_of(2);
    let far_y = if upper {
        near_y.saturating_sub(1)
    } else {
        (near_y + 1).min(plane.height - 1)
    };
    let (near, far) = (&plane.row(near_y)[..width], &plane.row(far_y)[..width]);
    if sampling.h == 1 {
        // h1v2: biased 1 for an upper row, 2 for a lower one.
        let bias = if upper { 1 } else { 2 };
        for ((o, &n), &f) in out.iter_mut().zip(near).zip(far) {
            *o = ((u16::from(n) * 3 + u16::from(f) + bias) >> 2) as u8;
        }
        return;
    }
    // h2v2: the vertical 3:1 sums, then 3:1 across them, biased 8 then 7.
    let sums = &mut sums[..width];
    for ((s, &n), &f) in sums.iter_mut().zip(near).zip(far) {
        *s = u16::from(n) * 3 + u16::from(f);
    }
    let edge = |this: u16, other: u16, bias: u16| ((this * 3 + other + bias) >> 4) as u8;
    out[0] = edge(sums[0], sums[0], 8);
    out[1] = edge(sums[0], sums[1], 7);
    // The inner columns without edge tests, so that the compiler can vectorize them.
    let inner = width - 1;
    let pairs = out[2..].chunks_exact_mut(2).take(inner - 1);
    for (((pair, &left), &this), &right) in
        pairs.zip(&sums[..inner]).zip(&sums[1..]).zip(&sums[2..])
    {
        pair[0] = ((this * 3 + left + 8) >> 4) as u8;
        pair[1] = ((this * 3 + right + 7) >> 4) as u8;
    }
    let last = &mut out[2 * inner..];
    last[0] = edge(sums[inner], sums[inner - 1], 8);
    if let Some(o) = last.get_mut(1) {
        *o = edge(sums[inner], sums[inner], 7);
    }
}

/// `FIX(x)` of the conversion: round(x · 2^16).
const SCALE_BITS: i32 = 16;
const ONE_HALF: i32 = 1 << (SCALE_BITS - 1);
const CR_R: i32 = 91_881; // FIX(1.40200)
const CB_B: i32 = 116_130; // FIX(1.77200)
const CR_G: i32 = 46_802; // FIX(0.71414)
const CB_G: i32 = 22_554; // FIX(0.34414)

/// One row of RGB from its Y, Cb and Cr samples, with the integers of libjpeg's tables:
/// R = Y + ⌊(1.402·Cr' + ½)⌋, G = Y + ⌊(−0.34414·Cb' − 0.71414·Cr' + ½)⌋, B = Y + ⌊(1.772·Cb' + ½)⌋ in
/// 16-bit fixed point (Cb' = Cb − 128), clamped to 0–255.
#[inline(always)]
fn convert_row(y: &[u8], cb: &[u8], cr: &[u8], rgb: &mut [u8]) {
    for (((px, &y), &cb), &cr) in rgb.chunks_exact_mut(3).zip(y).zip(cb).zip(cr) {
        let (y, cb, cr) = (i32::from(y), i32::from(cb) - 128, i32::from(cr) - 128);
        let r = y + ((CR_R * cr + ONE_HALF) >> SCALE_BITS);
        let g = y + ((ONE_HALF - CB_G * cb - CR_G * cr) >> SCALE_BITS);
        let b = y + ((CB_B * cb + ONE_HALF) >> SCALE_BITS);
        px[0] = r.clamp(0, 255) as u8;
        px[1] = g.clamp(0, 255) as u8;
        px[2] = b.clamp(0, 255) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_conversion_is_libjpegs_tables() {
        // jdcolor.c's tables, built as it builds them.
        let fix = |x: f64| (x * 65536.0 + 0.5) as i32;
        for cb in 0..=255i32 {
            for cr in (0..=255i32).step_by(5) {
                for y in [0i32, 1, 77, 128, 200, 254, 255] {
                    let (xb, xr) = (cb - 128, cr - 128);
                    let r = y + ((fix(1.40200) * xr + ONE_HALF) >> 16);
                    let g = y + ((-fix(0.34414) * xb + ONE_HALF + -fix(0.71414) * xr) >> 16);
                    let b = y + ((fix(1.77200) * xb + ONE_HALF) >> 16);
                    let mut px = [0u8; 3];
                    convert_row(&[y as u8], &[cb as u8], &[cr as u8], &mut px);
                    assert_eq!(px, [r, g, b].map(|v| v.clamp(0, 255) as u8));
                }
            }
        }
    }

    #[test]
    fn h2v2_rows_weigh_the_nearer_samples_three_to_one() {
        // A 4 × 2 chroma plane: its output rows 0–3 are 8 wide.
        let data = [10u8, 20, 30, 40, 50, 60, 70, 80];
        let plane = Plane {
            data: &data,
            stride: 4,
            width: 4,
            height: 2,
        };
        let mut sums = [0u16; 4];
        let mut out = [0u8; 8];
        upsample_row(
            &plane,
            Sampling { h: 2, v: 2 },
            true,
            1,
            &mut sums,
            &mut out,
        );
        // Row 1 leans on chroma row 1 (below): sums 3·10+50 = 80, 120, 160, 200.
        let expect = [
            (80 * 4 + 8) >> 4,
            (80 * 3 + 120 + 7) >> 4,
            (120 * 3 + 80 + 8) >> 4,
            (120 * 3 + 160 + 7) >> 4,
            (160 * 3 + 120 + 8) >> 4,
            (160 * 3 + 200 + 7) >> 4,
            (200 * 3 + 160 + 8) >> 4,
            (200 * 4 + 7) >> 4,
        ];
        assert_eq!(out, expect.map(|v: i32| v as u8));
        // Row 0 leans on itself above the first row: 4·10 = 40, …
        upsample_row(
            &plane,
            Sampling { h: 2, v: 2 },
            true,
            0,
            &mut sums,
            &mut out,
        );
        assert_eq!(out[0], ((40 * 4 + 8) >> 4) as u8);
    }
}
