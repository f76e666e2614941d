//! The synthetic catadioptric camera: a panorama warped into a 640×480 mirror image, with sensor noise.
//!
//! The mirror is a bright disc centred at (cx, cy) — not the image centre — between `r_inner` (the
//! camera's own reflection: a black lens, its metal ring, the dark body) and `r_outer` (the mirror's
//! chrome bevel, dark with two highlights, then the dark housing). Radius maps linearly to panorama
//! row (outer = row 0 = ceiling) and image angle θ to column by θ = −2π·j/W: exactly the geometry that
//! `unwrap` inverts (docs/cold.md, "Panoramas").

use super::render::PanoramaGeometry;
use crate::seed;
use image::RgbImage;
use rand::{Rng as _, RngCore};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The true mirror calibration of a synthetic camera, in the calibration format's field names.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Mirror {
    /// Mirror centre, x (pixels, sub-pixel).
    pub cx: f64,
    /// Mirror centre, y (pixels).
    pub cy: f64,
    /// Radius of the camera's reflection (pixels): inside it, no scene.
    pub r_inner: f64,
    /// Radius of the mirror's rim (pixels).
    pub r_outer: f64,
}

impl Mirror {
    /// A mirror for `seed`: centre a few pixels off the image centre, radii near 212 and 46 px.
    pub fn from_seed(seed: u64, image_width: u32, image_height: u32) -> Mirror {
        let mut rng = seed::rng(seed::derive(seed, "mirror", 0));
        let mut draw = |centre: f64, half: f64| {
            ((centre + half * (2.0 * rng.random::<f64>() - 1.0)) * 100.0).round() / 100.0
        };
        Mirror {
            cx: draw(f64::from(image_width) / 2.0, 12.0),
            cy: draw(f64::from(image_height) / 2.0, 9.0),
            r_outer: draw(212.0, 6.0),
            r_inner: draw(46.0, 5.0),
        }
    }

    /// Checks that the mirror fits the image and the radii are ordered.
    ///
    /// # Errors
    /// A message naming the bad field.
    pub fn validate(&self, image_width: u32, image_height: u32) -> crate::Result<()> {
        let ok = self.r_inner > 0.0
            && self.r_outer > self.r_inner + 4.0
            && self.cx - self.r_outer >= 0.0
            && self.cy - self.r_outer >= 0.0
            && self.cx + self.r_outer <= f64::from(image_width)
            && self.cy + self.r_outer <= f64::from(image_height);
        if ok {
            Ok(())
        } else {
            Err(crate::Error::invalid(format!(
                "mirror cx={} cy={} r_inner={} r_outer={} does not fit a {image_width}×{image_height} image \
                 (need 0 < r_inner < r_outer − 4 and the whole disc inside the image)",
                self.cx, self.cy, self.r_inner, self.r_outer
            )))
        }
    }
}

/// One output pixel's recipe: bilinear taps into the panorama, their weights, and a background share.
#[derive(Clone, Copy)]
struct Tap {
    index: [u32; 4],
    weight: [f32; 4],
    background: f32,
}

/// A precomputed warp from a panorama of `geometry` to the mirror image.
pub struct MirrorWarp {
    width: u32,
    height: u32,
    taps: Vec<Tap>,
}

/// The housing just beyond the mirror's bevel (it brightens a little further out).
const HOUSING: f32 = 12.0;
/// The camera's reflection: its black lens, the metal ring around the lens, the dark body around that.
const LENS: f32 = 4.0;
const LENS_RING: f32 = 40.0;
const BODY: f32 = 16.0;
/// Where the lens and its ring end, as fractions of `r_inner`.
const LENS_EDGE: f64 = 0.50;
const LENS_RING_EDGE: f64 = 0.58;
/// The mirror's chrome bevel just outside `r_outer`: dark, and bright where it reflects the lamps.
const BEVEL: f32 = 6.0;
const BEVEL_HIGHLIGHT: f32 = 190.0;
const BEVEL_PX: f64 = 2.0;
/// Image angles (radians) of the bevel's two highlights.
const HIGHLIGHTS: [(f64, f64); 2] = [(0.50, 0.72), (3.60, 3.80)];

/// `a` below `edge` and `b` above it, blended over one pixel.
fn step(a: f32, b: f32, edge: f64, r: f64) -> f32 {
    let t = (r - edge + 0.5).clamp(0.0, 1.0) as f32;
    a + (b - a) * t
}

/// What the camera sees where it does not see the scene in the mirror: inside `r_inner` its own
/// reflection (a black lens, the lens's metal ring, the dark body), outside `r_outer` the mirror's
/// chrome bevel (dark, with two highlights) and then the housing. A real rig shows the same rings
/// (docs/synth.md, "The camera"); they are what `calibrate` has to see past.
fn background(m: &Mirror, r: f64, theta: f64) -> f32 {
    if r <= m.r_inner {
        let lens = step(LENS, LENS_RING, LENS_EDGE * m.r_inner, r);
        step(lens, BODY, LENS_RING_EDGE * m.r_inner, r)
    } else {
        let a = theta.rem_euclid(2.0 * PI);
        let bevel = if HIGHLIGHTS.iter().any(|&(lo, hi)| a >= lo && a < hi) {
            BEVEL_HIGHLIGHT
        } else {
            BEVEL
        };
        let housing = HOUSING + 8.0 * ((r - m.r_outer) / 60.0).min(1.0) as f32;
        step(bevel, housing, m.r_outer + BEVEL_PX, r)
    }
}

impl MirrorWarp {
    /// Builds the warp for an image of `width × height` from panoramas of `pano_w × pano_h`.
    pub fn new(mirror: &Mirror, width: u32, height: u32, pano_w: u32, pano_h: u32) -> MirrorWarp {
        let mut taps = Vec::with_capacity((width * height) as usize);
        let (pw, ph) = (f64::from(pano_w), f64::from(pano_h));
        for y in 0..height {
            for x in 0..width {
                let (dx, dy) = (f64::from(x) - mirror.cx, f64::from(y) - mirror.cy);
                let r = dx.hypot(dy);
                // Soft edges: one pixel of blend at each rim.
                let alpha =
                    ((mirror.r_outer + 0.5 - r).min(r - mirror.r_inner + 0.5)).clamp(0.0, 1.0);
                let theta = dy.atan2(dx);
                let background = background(mirror, r, theta);
                if alpha <= 0.0 {
                    taps.push(Tap {
                        index: [0; 4],
                        weight: [0.0; 4],
                        background,
                    });
                    continue;
                }
                let jf = (-theta * pw / (2.0 * PI)).rem_euclid(pw);
                let fi = ((mirror.r_outer - r) / (mirror.r_outer - mirror.r_inner) * (ph - 1.0))
                    .clamp(0.0, ph - 1.0);
                let (j0, i0) = (jf.floor(), fi.floor());
                let (fj, ffi) = ((jf - j0) as f32, (fi - i0) as f32);
                let j0 = j0 as u32 % pano_w;
                let j1 = (j0 + 1) % pano_w;
                let i0 = i0 as u32;
                let i1 = (i0 + 1).min(pano_h - 1);
                // Vignetting: the mirror's rim is a little darker.
                let gain = (1.0
                    - 0.12 * ((r - mirror.r_inner) / (mirror.r_outer - mirror.r_inner)).powi(2))
                    as f32;
                let a = alpha as f32 * gain;
                taps.push(Tap {
                    index: [
                        i0 * pano_w + j0,
                        i0 * pano_w + j1,
                        i1 * pano_w + j0,
                        i1 * pano_w + j1,
                    ],
                    weight: [
                        (1.0 - fj) * (1.0 - ffi) * a,
                        fj * (1.0 - ffi) * a,
                        (1.0 - fj) * ffi * a,
                        fj * ffi * a,
                    ],
                    background: background * (1.0 - alpha as f32),
                });
            }
        }
        MirrorWarp {
            width,
            height,
            taps,
        }
    }

    /// Warps `pano` into a mirror image and adds sensor noise of standard deviation `noise` (grey levels),
    /// drawn from `noise_seed`.
    ///
    /// # Panics
    /// If `pano` is not the size the warp was built for.
    #[must_use = "the function returns the mirror image"]
    pub fn apply(&self, pano: &RgbImage, noise: f32, noise_seed: u64) -> RgbImage {
        let src = pano.as_raw();
        let max_index = self.taps.iter().flat_map(|t| t.index).max().unwrap_or(0) as usize;
        assert!(
            max_index * 3 + 2 < src.len(),
            "panorama smaller than the warp expects"
        );
        let mut rng = seed::rng(noise_seed);
        let mut out = vec![0u8; (self.width * self.height * 3) as usize];
        // One 64-bit draw per pixel: three 16-bit uniforms for the channels and one shared (luminance),
        // scaled so that their sum has the wanted standard deviation.
        let k = noise * (12.0f32).sqrt() / 65536.0;
        for (tap, px) in self.taps.iter().zip(out.chunks_exact_mut(3)) {
            let bits = rng.next_u64();
            let lum = ((bits >> 48) as f32 - 32768.0) * k * 0.6;
            let mut v = [tap.background; 3];
            if tap.weight[0] + tap.weight[1] + tap.weight[2] + tap.weight[3] > 0.0 {
                for t in 0..4 {
                    let i = tap.index[t] as usize * 3;
                    let w = tap.weight[t];
                    v[0] += w * f32::from(src[i]);
                    v[1] += w * f32::from(src[i + 1]);
                    v[2] += w * f32::from(src[i + 2]);
                }
            }
            for c in 0..3 {
                let n = (((bits >> (16 * c)) & 0xffff) as f32 - 32768.0) * k * 0.8 + lum;
                px[c] = (v[c] + n + 0.5).clamp(0.0, 255.0) as u8;
            }
        }
        RgbImage::from_raw(self.width, self.height, out)
            .expect("buffer has width × height × 3 bytes")
    }
}

/// The panorama geometry the synthetic camera renders at before warping (fine enough that the warp
/// samples it at about one panorama pixel per image pixel on the mirror's rim).
pub fn render_geometry() -> PanoramaGeometry {
    PanoramaGeometry::standard(1024, 192)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeded_mirror_is_off_centre_and_fits() {
        for s in 0..20 {
            let m = Mirror::from_seed(s, 640, 480);
            m.validate(640, 480).unwrap();
            assert!(m.cx != 320.0 || m.cy != 240.0);
        }
        assert_ne!(
            Mirror::from_seed(1, 640, 480),
            Mirror::from_seed(2, 640, 480)
        );
    }

    #[test]
    fn bad_mirrors_are_rejected_by_field() {
        let m = Mirror {
            cx: 320.0,
            cy: 240.0,
            r_inner: 50.0,
            r_outer: 40.0,
        };
        assert!(
            m.validate(640, 480)
                .unwrap_err()
                .to_string()
                .contains("r_inner=50")
        );
        let m = Mirror {
            cx: 100.0,
            cy: 240.0,
            r_inner: 40.0,
            r_outer: 200.0,
        };
        assert!(m.validate(640, 480).is_err());
    }

    #[test]
    fn warp_of_a_flat_panorama_is_flat_inside_the_ring() {
        let m = Mirror {
            cx: 322.3,
            cy: 236.8,
            r_inner: 45.0,
            r_outer: 210.0,
        };
        let warp = MirrorWarp::new(&m, 640, 480, 64, 16);
        let pano = RgbImage::from_pixel(64, 16, image::Rgb([200, 200, 200]));
        let img = warp.apply(&pano, 0.0, 1);
        // 100 px below the centre: the flat value, dimmed by the vignetting at that radius.
        let r = (0.3f64).hypot(100.2);
        let want = 200.0 * (1.0 - 0.12 * ((r - 45.0) / 165.0).powi(2));
        let got = f64::from(img.get_pixel(322, 337).0[0]);
        assert!((got - want).abs() <= 1.0, "{got} vs {want}");
        assert_eq!(img.get_pixel(5, 5).0[0], 20, "housing at the far corner");
        // The camera's reflection, from the centre out: lens, lens ring (0.50–0.58 × 45 px), body.
        let at = |dx: u32| img.get_pixel(322 + dx, 237).0[0];
        assert_eq!(
            (at(0), at(24), at(38)),
            (4, 40, 16),
            "lens, lens ring, body"
        );
        // The bevel just outside the rim: dark, and bright at a highlight (image angle 0.6 rad).
        assert_eq!(img.get_pixel(322, 237 - 211).0[0], 6, "the bevel above");
        let (s, c) = 0.6f64.sin_cos();
        let (x, y) = (322.3 + 211.0 * c, 236.8 + 211.0 * s);
        assert_eq!(
            img.get_pixel(x.round() as u32, y.round() as u32).0[0],
            190,
            "a highlight on the bevel"
        );
    }
}
