//! The renderer: one 2-D ray cast per azimuth column into a cylindrical panorama, lit per condition.
//!
//! Panorama geometry (shared with [`super::camera`]): column `j` of a `W`-column panorama looks along
//! bearing `yaw + 2π·j/W` (counter-clockwise from the robot's heading); row `i` of `H` looks at elevation
//! `top − (top − bottom)·i/(H−1)`, so row 0 sees the ceiling and row H−1 the floor beside the robot.

use super::path::Pose;
use super::plan::{FloorPlan, Material, Texture, Wall};
use crate::cold::Condition;
use image::RgbImage;
use std::f64::consts::PI;

/// Where the panorama looks: its size and elevation range, and the camera height.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PanoramaGeometry {
    /// Columns (a full turn).
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Elevation of row 0 (degrees above the horizon).
    pub top_deg: f64,
    /// Elevation of the last row (degrees; negative is below the horizon).
    pub bottom_deg: f64,
    /// Height of the mirror above the floor (m).
    pub camera_height: f64,
}

impl PanoramaGeometry {
    /// The synthetic camera's view: +42° (ceiling) to −38° (floor), mirror at 1.0 m.
    pub fn standard(width: u32, height: u32) -> Self {
        PanoramaGeometry {
            width,
            height,
            top_deg: 42.0,
            bottom_deg: -38.0,
            camera_height: 1.0,
        }
    }

    /// Elevation of row `i` in radians.
    pub fn elevation(&self, i: u32) -> f64 {
        let f = if self.height > 1 {
            f64::from(i) / f64::from(self.height - 1)
        } else {
            0.5
        };
        (self.top_deg - (self.top_deg - self.bottom_deg) * f).to_radians()
    }
}

/// The robot's own body as the camera sees it, in fractions of the panorama: (bearing from, bearing to,
/// first row as a fraction of the height). Bearings in degrees counter-clockwise from the heading.
/// Matches where the real panoramas show it (cold.md: columns 370–400 on all rows, rows 90–128 ×
/// columns 340–430 of 512 × 128).
pub const ROBOT_BODY: [(f64, f64, f64); 2] = [(239.0, 302.3, 0.703), (260.2, 281.3, 0.0)];

/// Per-condition lighting constants.
struct Lighting {
    condition: Condition,
    tint: [f32; 3],
    contrast: f32,
    exposure: f32,
    /// Direction towards the sun (unit), sunny only.
    sun: [f64; 3],
}

impl Lighting {
    fn new(condition: Condition) -> Self {
        let sun = {
            let v: [f64; 3] = [0.35, -0.75, 0.56];
            let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            [v[0] / n, v[1] / n, v[2] / n]
        };
        // (tint, contrast, exposure) per condition.
        let (tint, contrast, exposure) = match condition {
            Condition::Cloudy => ([0.97, 1.0, 1.04], 1.0, 1.0),
            Condition::Sunny => ([1.08, 1.0, 0.86], 1.25, 1.02),
            Condition::Night => ([1.06, 0.94, 0.74], 1.1, 0.95),
        };
        Lighting {
            condition,
            tint,
            contrast,
            exposure,
            sun,
        }
    }
}

/// A floor plan prepared for rendering: grids of room index, night lamp light and sunlit floor, computed
/// once per building so that a pixel costs a lookup instead of polygon tests and lamp sums.
pub struct Scene<'a> {
    plan: &'a FloorPlan,
    origin: [f64; 2],
    cols: usize,
    rows: usize,
    rooms: Vec<u8>,
    lamp_light: Vec<f32>,
    sunlit: Vec<bool>,
}

/// Grid cell size of the scene's lookups (m).
const CELL: f64 = 0.02;
/// Spread of a lamp's pool of light (m).
const LAMP_SIGMA: f64 = 1.6;
const NO_ROOM: u8 = u8::MAX;

impl<'a> Scene<'a> {
    /// Prepares `plan`.
    pub fn new(plan: &'a FloorPlan) -> Scene<'a> {
        let [x0, y0, x1, y1] = plan.bounds;
        let cols = ((x1 - x0) / CELL).ceil() as usize;
        let rows = ((y1 - y0) / CELL).ceil() as usize;
        let centre =
            |c: usize, r: usize| [x0 + (c as f64 + 0.5) * CELL, y0 + (r as f64 + 0.5) * CELL];
        let mut rooms = vec![NO_ROOM; cols * rows];
        let mut lamp_light = vec![0f32; cols * rows];
        let mut sunlit = vec![false; cols * rows];
        let sun = Lighting::new(Condition::Sunny);
        for r in 0..rows {
            for c in 0..cols {
                let q = centre(c, r);
                let room = plan.room_at(q[0], q[1]);
                rooms[r * cols + c] = room.map_or(NO_ROOM, |i| i as u8);
                // Lamps all hang at the ceiling, so a lamp's Gaussian splits into a horizontal factor
                // (summed here) and a vertical one (applied per pixel).
                lamp_light[r * cols + c] = plan
                    .lamps
                    .iter()
                    .map(|l| {
                        let d2 = (q[0] - l.at[0]).powi(2) + (q[1] - l.at[1]).powi(2);
                        (-d2 / (2.0 * LAMP_SIGMA * LAMP_SIGMA)).exp() as f32
                    })
                    .sum();
                sunlit[r * cols + c] = in_sun_patch(plan, &sun, q, room);
            }
        }
        Scene {
            plan,
            origin: [x0, y0],
            cols,
            rows,
            rooms,
            lamp_light,
            sunlit,
        }
    }

    fn cell(&self, q: [f64; 2]) -> Option<usize> {
        let c = ((q[0] - self.origin[0]) / CELL).floor();
        let r = ((q[1] - self.origin[1]) / CELL).floor();
        if c < 0.0 || r < 0.0 || c as usize >= self.cols || r as usize >= self.rows {
            return None;
        }
        Some(r as usize * self.cols + c as usize)
    }

    fn room(&self, q: [f64; 2]) -> Option<usize> {
        self.cell(q)
            .map(|i| self.rooms[i])
            .filter(|&r| r != NO_ROOM)
            .map(usize::from)
    }
}

#[derive(Clone, Copy)]
enum HitKind {
    Wall {
        wall: usize,
        along: f64,
        from_left: bool,
    },
    Furniture {
        index: usize,
        t_out: f64,
        u: f64,
        normal: [f64; 2],
    },
}

#[derive(Clone, Copy)]
struct Hit {
    t: f64,
    kind: HitKind,
}

/// Renders the panorama seen from `pose` under `condition` into a new image.
#[must_use = "the function returns the rendered panorama"]
pub fn render_panorama(
    scene: &Scene,
    condition: Condition,
    pose: &Pose,
    geometry: &PanoramaGeometry,
) -> RgbImage {
    let mut image = RgbImage::new(geometry.width, geometry.height);
    render_panorama_into(scene, condition, pose, geometry, &mut image);
    image
}

/// Renders into `out` (which must be `geometry.width × geometry.height`).
///
/// # Panics
/// If `out` has another size.
pub fn render_panorama_into(
    scene: &Scene,
    condition: Condition,
    pose: &Pose,
    geometry: &PanoramaGeometry,
    out: &mut RgbImage,
) {
    assert_eq!(
        out.dimensions(),
        (geometry.width, geometry.height),
        "output size must match the geometry"
    );
    let plan = scene.plan;
    let light = Lighting::new(condition);
    let tans: Vec<f64> = (0..geometry.height)
        .map(|i| geometry.elevation(i).tan())
        .collect();
    let origin = [pose.x, pose.y];
    let mut hits: Vec<Hit> = Vec::with_capacity(16);
    for j in 0..geometry.width {
        let rel = 2.0 * PI * f64::from(j) / f64::from(geometry.width);
        let bearing = pose.yaw + rel;
        let dir = [bearing.cos(), bearing.sin()];
        cast(plan, origin, dir, &mut hits);
        let rel_deg = rel.to_degrees();
        for (i, &tan) in tans.iter().enumerate() {
            let frac = i as f64 / f64::from(geometry.height.max(2) - 1);
            let rgb = if let Some(shade) = robot_body(rel_deg, frac) {
                [shade * light.exposure; 3]
            } else {
                let c = shade_ray(
                    scene,
                    &light,
                    origin,
                    dir,
                    tan,
                    geometry.camera_height,
                    &hits,
                );
                grade(&light, c)
            };
            out.put_pixel(j, i as u32, image::Rgb(rgb.map(to_u8)));
        }
    }
}

fn robot_body(rel_deg: f64, row_frac: f64) -> Option<f32> {
    let [(b0, b1, r0), (s0, s1, _)] = ROBOT_BODY;
    if rel_deg >= s0 && rel_deg < s1 {
        Some(0.30 + 0.05 * row_frac as f32)
    } else if rel_deg >= b0 && rel_deg < b1 && row_frac >= r0 {
        Some(0.16 + 0.10 * (row_frac as f32 - 0.7))
    } else {
        None
    }
}

fn to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
}

fn grade(light: &Lighting, c: [f32; 3]) -> [f32; 3] {
    std::array::from_fn(|k| {
        ((c[k] * light.tint[k] * light.exposure - 0.5) * light.contrast + 0.5).max(0.0)
    })
}

/// Collects every wall and furniture hit along the ray, nearest first, up to the first full-height wall.
fn cast(plan: &FloorPlan, p: [f64; 2], r: [f64; 2], hits: &mut Vec<Hit>) {
    hits.clear();
    for (index, w) in plan.walls.iter().enumerate() {
        if let Some((t, along, from_left)) = ray_segment(p, r, w) {
            hits.push(Hit {
                t,
                kind: HitKind::Wall {
                    wall: index,
                    along,
                    from_left,
                },
            });
        }
    }
    for (index, f) in plan.furniture.iter().enumerate() {
        if let Some((t_in, t_out, u, normal)) = ray_box(p, r, f.min, f.max) {
            hits.push(Hit {
                t: t_in,
                kind: HitKind::Furniture {
                    index,
                    t_out,
                    u,
                    normal,
                },
            });
        }
    }
    hits.sort_by(|a, b| a.t.total_cmp(&b.t));
    if let Some(end) = hits.iter().position(|h| match h.kind {
        HitKind::Wall { wall, .. } => plan.walls[wall].z0 <= 0.0,
        HitKind::Furniture { .. } => false,
    }) {
        hits.truncate(end + 1);
    }
}

fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// Ray p + t·r against the wall segment: (t, distance along the wall from `a`, hit from the left side).
fn ray_segment(p: [f64; 2], r: [f64; 2], w: &Wall) -> Option<(f64, f64, bool)> {
    let d = [w.b[0] - w.a[0], w.b[1] - w.a[1]];
    let denom = cross(r, d);
    if denom.abs() < 1e-12 {
        return None;
    }
    let ap = [w.a[0] - p[0], w.a[1] - p[1]];
    let t = cross(ap, d) / denom;
    let s = cross(ap, r) / denom;
    if t <= 1e-6 || !(0.0..=1.0).contains(&s) {
        return None;
    }
    let len = d[0].hypot(d[1]);
    let from_left = cross(d, [p[0] - w.a[0], p[1] - w.a[1]]) > 0.0;
    Some((t, s * len, from_left))
}

/// Ray against an axis-aligned box (slab method): entry t, exit t, coordinate along the entry face, its normal.
fn ray_box(
    p: [f64; 2],
    r: [f64; 2],
    min: [f64; 2],
    max: [f64; 2],
) -> Option<(f64, f64, f64, [f64; 2])> {
    let mut t_in = f64::NEG_INFINITY;
    let mut t_out = f64::INFINITY;
    let mut axis = 0;
    for k in 0..2 {
        if r[k].abs() < 1e-12 {
            if p[k] < min[k] || p[k] > max[k] {
                return None;
            }
            continue;
        }
        let (a, b) = ((min[k] - p[k]) / r[k], (max[k] - p[k]) / r[k]);
        let (near, far) = if a < b { (a, b) } else { (b, a) };
        if near > t_in {
            t_in = near;
            axis = k;
        }
        t_out = t_out.min(far);
    }
    if t_in > t_out || t_in <= 1e-6 {
        return None;
    }
    let mut normal = [0.0; 2];
    normal[axis] = -r[axis].signum();
    let u = p[1 - axis] + t_in * r[1 - axis];
    Some((t_in, t_out, u, normal))
}

/// The colour seen along one ray (column direction `r`, elevation tangent `tan`).
fn shade_ray(
    scene: &Scene,
    light: &Lighting,
    p: [f64; 2],
    r: [f64; 2],
    tan: f64,
    cam_h: f64,
    hits: &[Hit],
) -> [f32; 3] {
    let plan = scene.plan;
    let at = |t: f64| [p[0] + t * r[0], p[1] + t * r[1]];
    let horizontal = if tan < 0.0 {
        Some((cam_h / -tan, false))
    } else if tan > 0.0 {
        Some(((plan.ceiling - cam_h) / tan, true))
    } else {
        None
    };
    for hit in hits {
        if let Some((t_h, ceiling)) = horizontal
            && t_h < hit.t
        {
            return floor_or_ceiling(scene, light, at(t_h), ceiling);
        }
        let z = cam_h + hit.t * tan;
        match hit.kind {
            HitKind::Wall {
                wall,
                along,
                from_left,
            } => {
                let w = &plan.walls[wall];
                if z >= w.z0 && z <= w.z1 {
                    return wall_colour(scene, light, w, along, z, from_left, at(hit.t));
                }
            }
            HitKind::Furniture {
                index,
                t_out,
                u,
                normal,
            } => {
                let f = &plan.furniture[index];
                if (0.0..=f.height).contains(&z) {
                    let lit = surface_light(scene, light, at(hit.t), z, Some(normal));
                    return scale(texture(&f.material, u, z), lit);
                }
                if tan < 0.0 && f.height < cam_h {
                    let t_top = (cam_h - f.height) / -tan;
                    if t_top >= hit.t && t_top <= t_out {
                        let q = at(t_top);
                        let lit = surface_light(scene, light, q, f.height, None);
                        return scale(texture(&f.material, q[0], q[1]), lit * 1.05);
                    }
                }
            }
        }
    }
    match horizontal {
        Some((t_h, ceiling)) => floor_or_ceiling(scene, light, at(t_h), ceiling),
        None => [0.5; 3],
    }
}

fn scale(c: [f32; 3], k: f32) -> [f32; 3] {
    c.map(|v| v * k)
}

fn floor_or_ceiling(scene: &Scene, light: &Lighting, q: [f64; 2], ceiling: bool) -> [f32; 3] {
    let plan = scene.plan;
    let Some(room) = scene.room(q) else {
        return [0.1; 3];
    };
    let style = &plan.rooms[room].style;
    if ceiling {
        for lamp in &plan.lamps {
            if (q[0] - lamp.at[0]).abs() < lamp.half && (q[1] - lamp.at[1]).abs() < lamp.half {
                let edge =
                    (q[0] - lamp.at[0]).abs().max((q[1] - lamp.at[1]).abs()) > lamp.half - 0.04;
                return match (light.condition, edge) {
                    (_, true) => [0.70; 3],
                    (Condition::Night, false) => [1.7, 1.6, 1.4],
                    (_, false) => [0.97, 0.97, 0.99],
                };
            }
        }
        // Lamps shine down: the ceiling itself gets only the light bounced back up.
        let lit = match light.condition {
            Condition::Night => surface_light(scene, light, q, 0.0, None) * 0.45,
            _ => surface_light(scene, light, q, plan.ceiling, None) * 1.05,
        };
        scale(texture(&style.ceiling, q[0], q[1]), lit)
    } else {
        let mut lit = surface_light(scene, light, q, 0.0, None) * 0.92;
        if light.condition == Condition::Sunny && scene.cell(q).is_some_and(|i| scene.sunlit[i]) {
            lit *= 2.1;
        }
        scale(texture(&style.floor, q[0], q[1]), lit)
    }
}

/// Whether sunlight through a window of the south façade falls on floor point q.
fn in_sun_patch(plan: &FloorPlan, light: &Lighting, q: [f64; 2], room: Option<usize>) -> bool {
    let s = light.sun;
    let south = plan.bounds[1];
    // Travel from q towards the sun until the façade plane y = south.
    if s[1] >= 0.0 {
        return false;
    }
    let t = (south - q[1]) / s[1];
    let (x, z) = (q[0] + t * s[0], t * s[2]);
    // Only through the façade of the room that q is in (partition walls cast the rest into shade).
    plan.walls.iter().any(|w| {
        w.a[1] == south
            && w.b[1] == south
            && w.left == room
            && w.windows.iter().any(|win| {
                let u = x - plan.bounds[0];
                u > win.u0 && u < win.u1 && z > win.z0 && z < win.z1 && x >= w.a[0] && x <= w.b[0]
            })
    })
}

fn wall_colour(
    scene: &Scene,
    light: &Lighting,
    w: &Wall,
    along: f64,
    z: f64,
    from_left: bool,
    q: [f64; 2],
) -> [f32; 3] {
    let plan = scene.plan;
    let u = w.u_base + along;
    for win in &w.windows {
        if u >= win.u0 && u <= win.u1 && z >= win.z0 && z <= win.z1 {
            let frame = 0.045;
            let mid = 0.5 * (win.u0 + win.u1);
            let on_frame = u - win.u0 < frame
                || win.u1 - u < frame
                || z - win.z0 < frame
                || win.z1 - z < frame
                || (u - mid).abs() < frame * 0.5;
            if on_frame {
                return match light.condition {
                    Condition::Night => [0.12; 3],
                    _ => [0.80; 3],
                };
            }
            let h = ((z - win.z0) / (win.z1 - win.z0)) as f32;
            return match light.condition {
                Condition::Cloudy => {
                    let tree = value_noise(u * 1.5, z * 1.5);
                    let sky = if h < 0.35 + 0.3 * tree { 0.62 } else { 0.92 };
                    [sky * 0.95, sky * 0.97, sky]
                }
                Condition::Sunny => [1.35, 1.32, 1.25],
                Condition::Night => [0.03, 0.035, 0.05 + 0.02 * h],
            };
        }
    }
    let room = if from_left { w.left } else { w.right };
    let Some(room) = room else {
        return [0.2; 3];
    };
    let d = [w.b[0] - w.a[0], w.b[1] - w.a[1]];
    let len = d[0].hypot(d[1]);
    let n = if from_left {
        [-d[1] / len, d[0] / len]
    } else {
        [d[1] / len, -d[0] / len]
    };
    let lit = surface_light(scene, light, q, z, Some(n));
    let mut c = texture(&plan.rooms[room].style.wall, u, z);
    if z < 0.1 {
        // Skirting board.
        c = [0.35, 0.33, 0.30];
    }
    scale(c, lit)
}

/// How much light falls on a surface point: diffuse daylight by day, lamp pools at night.
fn surface_light(
    scene: &Scene,
    light: &Lighting,
    q: [f64; 2],
    z: f64,
    normal: Option<[f64; 2]>,
) -> f32 {
    let facing = normal.map_or(1.0, |n| 0.86 + 0.14 * (n[0] * 0.6 + n[1] * 0.8).abs()) as f32;
    match light.condition {
        Condition::Cloudy => 0.86 * facing,
        Condition::Sunny => 0.90 * facing,
        Condition::Night => {
            let dz = scene.plan.ceiling - z;
            // A rational stand-in for the vertical Gaussian: same width, no exp per pixel.
            let vertical = (1.0 / (1.0 + dz * dz / (2.0 * LAMP_SIGMA * LAMP_SIGMA))) as f32;
            let pool = scene.cell(q).map_or(0.0, |i| scene.lamp_light[i]);
            (0.12 + 0.95 * pool * vertical).min(1.2) * facing
        }
    }
}

/// A cheap integer hash of a lattice point, in 0..1.
fn hash2(x: i64, y: i64) -> f32 {
    let mut h = (x as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15)
        ^ (y as u64).wrapping_mul(0xc2b2_ae3d_27d4_eb4f);
    h ^= h >> 29;
    h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    h ^= h >> 32;
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// floor() for the building's coordinate range, without a libm call.
fn floor_i(v: f64) -> i64 {
    let i = v as i64;
    if (i as f64) > v { i - 1 } else { i }
}

/// `v` modulo `p`, in 0..p.
fn modulo(v: f64, p: f64) -> f64 {
    v - floor_i(v / p) as f64 * p
}

/// Smooth value noise in 0..1.
fn value_noise(x: f64, y: f64) -> f32 {
    let (ix, iy) = (floor_i(x), floor_i(y));
    let (fx, fy) = ((x - ix as f64) as f32, (y - iy as f64) as f32);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let a = hash2(ix, iy) + sx * (hash2(ix + 1, iy) - hash2(ix, iy));
    let b = hash2(ix, iy + 1) + sx * (hash2(ix + 1, iy + 1) - hash2(ix, iy + 1));
    a + sy * (b - a)
}

/// The material's colour at surface coordinates (u, v) in metres.
fn texture(m: &Material, u: f64, v: f64) -> [f32; 3] {
    let mottle = 0.06 * (value_noise(u * 3.0, v * 3.0) - 0.5);
    let factor = match m.texture {
        Texture::Plain => 1.0 + mottle,
        Texture::Stripes { period } => {
            let phase = modulo(u / f64::from(period), 1.0);
            (if phase < 0.5 { 1.08 } else { 0.92 }) + mottle
        }
        Texture::Tiles { width, height } => {
            let (w, h) = (f64::from(width), f64::from(height));
            let (fu, fv) = (modulo(u, w), modulo(v, h));
            if fu < 0.012 || fv < 0.012 {
                0.62
            } else {
                0.96 + 0.08 * hash2(floor_i(u / w), floor_i(v / h)) + mottle * 0.5
            }
        }
        Texture::Wood => {
            let grain = (2.0 * PI * (u / 0.09 + 1.5 * f64::from(value_noise(u * 0.7, v * 5.0))))
                .sin() as f32;
            let plank = if modulo(v / 0.18, 1.0) < 0.04 {
                0.75
            } else {
                1.0
            };
            (1.0 + 0.08 * grain) * plank
        }
        Texture::Speckle => {
            1.0 + 0.2 * (hash2(floor_i(u * 50.0), floor_i(v * 50.0)) - 0.5) + 1.5 * mottle
        }
    };
    m.albedo.map(|a| a * factor)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::plan::FloorPlan;

    fn mean(img: &RgbImage) -> f64 {
        img.as_raw().iter().map(|&v| f64::from(v)).sum::<f64>() / img.as_raw().len() as f64
    }

    #[test]
    fn night_is_darker_than_cloudy_and_sunny_brightest_at_windows() {
        let plan = FloorPlan::freiburg_a();
        let plan = Scene::new(&plan);
        let g = PanoramaGeometry::standard(256, 64);
        // In the large office, facing the north windows.
        let pose = Pose {
            time_us: 0,
            x: 5.0,
            y: 2.2,
            yaw: PI / 2.0,
        };
        let cloudy = render_panorama(&plan, Condition::Cloudy, &pose, &g);
        let night = render_panorama(&plan, Condition::Night, &pose, &g);
        let sunny = render_panorama(&plan, Condition::Sunny, &pose, &g);
        assert!(
            mean(&night) < 0.75 * mean(&cloudy),
            "{} vs {}",
            mean(&night),
            mean(&cloudy)
        );
        let saturated = |img: &RgbImage| {
            img.pixels()
                .filter(|p| p.0.iter().all(|&v| v == 255))
                .count()
        };
        assert!(
            saturated(&sunny) > saturated(&cloudy) + 50,
            "blown-out windows when sunny"
        );
    }

    #[test]
    fn rooms_look_different_and_the_two_offices_alike() {
        let plan = FloorPlan::freiburg_a();
        let plan = Scene::new(&plan);
        let g = PanoramaGeometry::standard(256, 64);
        let view = |x: f64, y: f64| {
            render_panorama(
                &plan,
                Condition::Cloudy,
                &Pose {
                    time_us: 0,
                    x,
                    y,
                    yaw: 0.0,
                },
                &g,
            )
        };
        let diff = |a: &RgbImage, b: &RgbImage| {
            a.as_raw()
                .iter()
                .zip(b.as_raw())
                .map(|(&p, &q)| (f64::from(p) - f64::from(q)).abs())
                .sum::<f64>()
                / a.as_raw().len() as f64
        };
        let office1 = view(-4.7, 2.8);
        let office2 = view(-1.2, 2.8);
        let kitchen = view(-7.7, -3.0);
        assert!(diff(&office1, &office2) < 0.5 * diff(&office1, &kitchen));
    }

    #[test]
    fn robot_body_is_where_the_real_one_is() {
        let plan = FloorPlan::freiburg_a();
        let plan = Scene::new(&plan);
        let g = PanoramaGeometry::standard(512, 128);
        let img = render_panorama(
            &plan,
            Condition::Cloudy,
            &Pose {
                time_us: 0,
                x: 0.0,
                y: 0.0,
                yaw: 0.3,
            },
            &g,
        );
        let a = img.get_pixel(380, 10).0;
        let b = img.get_pixel(385, 60).0;
        assert_eq!(a[0], a[2], "the strut is grey");
        assert!(b[0] < 100 && img.get_pixel(350, 120).0[0] < 80);
    }
}
