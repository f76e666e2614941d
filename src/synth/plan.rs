//! The synthetic building's floor plan: COLD-Freiburg part A's nine rooms off a long corridor, with walls,
//! doors, windows, furniture and ceiling lamps. Everything is in metres, in the frame the poses use.

use serde::Serialize;

/// Ceiling height (m).
pub const CEILING: f64 = 2.6;
/// Height of a door opening (m); the wall above it is a lintel.
pub const DOOR_TOP: f64 = 2.05;

/// How a surface's colour varies across it (coordinates in metres along the surface).
#[derive(Debug, Clone, Copy, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Texture {
    /// Paint with a faint mottle.
    Plain,
    /// Vertical stripes (wallpaper, acoustic panels) of the given period.
    Stripes {
        /// Stripe period (m).
        period: f32,
    },
    /// A tile or brick grid with dark grout.
    Tiles {
        /// Tile width (m).
        width: f32,
        /// Tile height (m).
        height: f32,
    },
    /// Wood grain.
    Wood,
    /// Coarse speckle (carpet, concrete).
    Speckle,
}

/// A surface appearance: base colour (linear, 0..1) and texture.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Material {
    /// Base colour, RGB in 0..1.
    pub albedo: [f32; 3],
    /// Pattern across the surface.
    pub texture: Texture,
}

const fn mat(r: f32, g: f32, b: f32, texture: Texture) -> Material {
    Material {
        albedo: [r, g, b],
        texture,
    }
}

/// How a room looks: its walls, floor and ceiling.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RoomStyle {
    /// Wall surfaces facing into the room.
    pub wall: Material,
    /// The floor.
    pub floor: Material,
    /// The ceiling.
    pub ceiling: Material,
}

/// One room: its COLD label, its outline, its look.
#[derive(Debug, Clone, Serialize)]
pub struct Room {
    /// The COLD label, e.g. `CR-A`.
    pub label: String,
    /// The outline, counter-clockwise, in metres. The rooms partition the building.
    pub polygon: Vec<[f64; 2]>,
    /// Appearance.
    pub style: RoomStyle,
}

/// A window in a wall, in the wall's own coordinates.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Window {
    /// Start along the wall, metres from the wall's first end.
    pub u0: f64,
    /// End along the wall.
    pub u1: f64,
    /// Sill height (m).
    pub z0: f64,
    /// Top height (m).
    pub z1: f64,
}

/// A vertical wall piece from `a` to `b`, covering heights `z0..z1`, seen from both sides.
#[derive(Debug, Clone, Serialize)]
pub struct Wall {
    /// First end (m).
    pub a: [f64; 2],
    /// Second end (m).
    pub b: [f64; 2],
    /// Bottom height (0 for a wall, the door top for a lintel).
    pub z0: f64,
    /// Top height (the ceiling).
    pub z1: f64,
    /// Room on the left of a→b (index into the rooms), if inside the building.
    pub left: Option<usize>,
    /// Room on the right of a→b.
    pub right: Option<usize>,
    /// Offset of `a` along the original wall line, so textures continue across door gaps.
    pub u_base: f64,
    /// Windows (exterior walls only), in the original wall line's coordinates.
    pub windows: Vec<Window>,
}

/// An axis-aligned furniture box standing on the floor.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Furniture {
    /// Minimum corner (x, y).
    pub min: [f64; 2],
    /// Maximum corner (x, y).
    pub max: [f64; 2],
    /// Height (m).
    pub height: f64,
    /// Appearance.
    pub material: Material,
}

/// A ceiling lamp: a square panel, lit at night.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Lamp {
    /// Centre (x, y).
    pub at: [f64; 2],
    /// Half the panel's side (m).
    pub half: f64,
}

/// The whole building.
#[derive(Debug, Clone, Serialize)]
pub struct FloorPlan {
    /// Outer bounds: min x, min y, max x, max y.
    pub bounds: [f64; 4],
    /// Ceiling height (m).
    pub ceiling: f64,
    /// The rooms; their polygons partition `bounds`.
    pub rooms: Vec<Room>,
    /// Wall pieces, with door openings already cut out.
    pub walls: Vec<Wall>,
    /// Furniture.
    pub furniture: Vec<Furniture>,
    /// Ceiling lamps.
    pub lamps: Vec<Lamp>,
}

fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<[f64; 2]> {
    vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
}

// Materials. The two two-person offices share theirs on purpose: visual aliasing.
const CORRIDOR: RoomStyle = RoomStyle {
    wall: mat(0.80, 0.78, 0.72, Texture::Plain),
    floor: mat(
        0.42,
        0.44,
        0.46,
        Texture::Tiles {
            width: 0.5,
            height: 0.5,
        },
    ),
    ceiling: mat(
        0.86,
        0.86,
        0.84,
        Texture::Tiles {
            width: 0.62,
            height: 0.62,
        },
    ),
};
const ONE_PERSON: RoomStyle = RoomStyle {
    wall: mat(0.86, 0.80, 0.55, Texture::Plain),
    floor: mat(0.55, 0.36, 0.20, Texture::Wood),
    ceiling: mat(0.90, 0.90, 0.88, Texture::Plain),
};
const TWO_PERSON: RoomStyle = RoomStyle {
    wall: mat(0.62, 0.72, 0.82, Texture::Stripes { period: 0.4 }),
    floor: mat(0.30, 0.32, 0.40, Texture::Speckle),
    ceiling: mat(0.90, 0.90, 0.90, Texture::Plain),
};
const KITCHEN: RoomStyle = RoomStyle {
    wall: mat(
        0.90,
        0.90,
        0.88,
        Texture::Tiles {
            width: 0.15,
            height: 0.15,
        },
    ),
    floor: mat(
        0.60,
        0.28,
        0.22,
        Texture::Tiles {
            width: 0.3,
            height: 0.3,
        },
    ),
    ceiling: mat(0.92, 0.92, 0.92, Texture::Plain),
};
const LARGE_OFFICE: RoomStyle = RoomStyle {
    wall: mat(0.64, 0.78, 0.56, Texture::Plain),
    floor: mat(0.36, 0.30, 0.26, Texture::Speckle),
    ceiling: mat(
        0.88,
        0.88,
        0.86,
        Texture::Tiles {
            width: 0.62,
            height: 0.62,
        },
    ),
};
const PRINTER: RoomStyle = RoomStyle {
    wall: mat(0.84, 0.52, 0.30, Texture::Plain),
    floor: mat(0.45, 0.45, 0.45, Texture::Speckle),
    ceiling: mat(0.86, 0.86, 0.86, Texture::Plain),
};
const STAIRS: RoomStyle = RoomStyle {
    wall: mat(0.62, 0.60, 0.58, Texture::Speckle),
    floor: mat(0.50, 0.50, 0.52, Texture::Speckle),
    ceiling: mat(0.80, 0.80, 0.80, Texture::Plain),
};
const TOILET: RoomStyle = RoomStyle {
    wall: mat(
        0.78,
        0.86,
        0.92,
        Texture::Tiles {
            width: 0.2,
            height: 0.2,
        },
    ),
    floor: mat(
        0.82,
        0.82,
        0.80,
        Texture::Tiles {
            width: 0.2,
            height: 0.2,
        },
    ),
    ceiling: mat(0.94, 0.94, 0.94, Texture::Plain),
};

const WOOD: Material = mat(0.62, 0.42, 0.24, Texture::Wood);
const GREY_METAL: Material = mat(0.52, 0.54, 0.56, Texture::Plain);
const BOOKS: Material = mat(0.50, 0.20, 0.16, Texture::Stripes { period: 0.06 });
const WHITE: Material = mat(0.92, 0.92, 0.90, Texture::Plain);
const DARK: Material = mat(0.18, 0.18, 0.20, Texture::Plain);
const CONCRETE: Material = mat(0.66, 0.64, 0.60, Texture::Speckle);
const GREEN: Material = mat(0.20, 0.45, 0.18, Texture::Speckle);
const CUBICLE: Material = mat(0.35, 0.48, 0.62, Texture::Plain);

/// Room indices, in the order of [`crate::cold::FREIBURG_A_ROOMS`].
const PO1: usize = 0;
const PO2_1: usize = 1;
const PO2_2: usize = 2;
const CR: usize = 3;
const KT: usize = 4;
const LO: usize = 5;
const PA: usize = 6;
const ST: usize = 7;
const TL: usize = 8;

/// Builds walls along one straight line, cutting door openings (with lintels) into it.
struct WallBuilder {
    walls: Vec<Wall>,
}

impl WallBuilder {
    /// A wall on the line a→b, split at `breaks` (positions along the line where the room on either side
    /// changes: `(u, left, right)` applies from u on), with `doors` (u0, u1) cut out and `windows`.
    fn line(
        &mut self,
        a: [f64; 2],
        b: [f64; 2],
        sides: &[(f64, Option<usize>, Option<usize>)],
        doors: &[(f64, f64)],
        windows: &[Window],
    ) {
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let dir = [(b[0] - a[0]) / len, (b[1] - a[1]) / len];
        let at = |u: f64| [a[0] + dir[0] * u, a[1] + dir[1] * u];
        // Cut points: side changes and door edges.
        let mut cuts: Vec<f64> = vec![0.0, len];
        cuts.extend(sides.iter().map(|s| s.0));
        for &(d0, d1) in doors {
            cuts.push(d0);
            cuts.push(d1);
        }
        cuts.sort_by(f64::total_cmp);
        cuts.dedup_by(|x, y| (*x - *y).abs() < 1e-9);
        for pair in cuts.windows(2) {
            let (u0, u1) = (pair[0], pair[1]);
            let mid = 0.5 * (u0 + u1);
            let side = sides
                .iter()
                .rev()
                .find(|s| s.0 <= mid)
                .expect("sides start at u = 0");
            let in_door = doors.iter().any(|&(d0, d1)| mid > d0 && mid < d1);
            let piece_windows: Vec<Window> = windows
                .iter()
                .filter(|w| w.u1 > u0 && w.u0 < u1)
                .copied()
                .collect();
            self.walls.push(Wall {
                a: at(u0),
                b: at(u1),
                z0: if in_door { DOOR_TOP } else { 0.0 },
                z1: CEILING,
                left: side.1,
                right: side.2,
                u_base: u0,
                windows: if in_door { Vec::new() } else { piece_windows },
            });
        }
    }
}

fn window(u0: f64, u1: f64) -> Window {
    Window {
        u0,
        u1,
        z0: 0.9,
        z1: 2.2,
    }
}

impl FloorPlan {
    /// The synthetic stand-in for COLD-Freiburg part A: a 20 m × 10 m floor with an L-shaped corridor
    /// (CR-A), four rooms north of it (1PO-A, 2PO1-A, 2PO2-A, LO-A) and four south (KT-A, PA-A, ST-A, TL-A).
    pub fn freiburg_a() -> FloorPlan {
        let styles = [
            ONE_PERSON,
            TWO_PERSON,
            TWO_PERSON,
            CORRIDOR,
            KITCHEN,
            LARGE_OFFICE,
            PRINTER,
            STAIRS,
            TOILET,
        ];
        let polygons = [
            rect(-10.0, 1.0, -6.5, 5.0),
            rect(-6.5, 1.0, -3.0, 5.0),
            rect(-3.0, 1.0, 0.5, 5.0),
            vec![
                [-10.0, -1.0],
                [6.0, -1.0],
                [6.0, -5.0],
                [10.0, -5.0],
                [10.0, 1.0],
                [-10.0, 1.0],
            ],
            rect(-10.0, -5.0, -5.5, -1.0),
            rect(0.5, 1.0, 10.0, 5.0),
            rect(-5.5, -5.0, -2.0, -1.0),
            rect(-2.0, -5.0, 2.5, -1.0),
            rect(2.5, -5.0, 6.0, -1.0),
        ];
        let rooms = crate::cold::FREIBURG_A_ROOMS
            .iter()
            .zip(polygons)
            .zip(styles)
            .map(|((label, polygon), style)| Room {
                label: label.to_string(),
                polygon,
                style,
            })
            .collect();

        let mut w = WallBuilder { walls: Vec::new() };
        // Lines run west→east or south→north; "left" is north or west respectively.
        // North exterior wall, y = 5 (u = x + 10). Outside is on the left.
        w.line(
            [-10.0, 5.0],
            [10.0, 5.0],
            &[
                (0.0, None, Some(PO1)),
                (3.5, None, Some(PO2_1)),
                (7.0, None, Some(PO2_2)),
                (10.5, None, Some(LO)),
            ],
            &[],
            &[
                window(0.8, 2.4),
                window(4.4, 6.0),
                window(7.9, 9.5),
                window(11.5, 13.5),
                window(15.0, 17.0),
                window(18.0, 19.5),
            ],
        );
        // South exterior wall, y = -5 (u = x + 10). Outside on the right.
        w.line(
            [-10.0, -5.0],
            [10.0, -5.0],
            &[
                (0.0, Some(KT), None),
                (4.5, Some(PA), None),
                (8.0, Some(ST), None),
                (12.5, Some(TL), None),
                (16.0, Some(CR), None),
            ],
            &[],
            &[
                window(1.5, 3.0),
                window(5.5, 7.0),
                Window {
                    u0: 9.0,
                    u1: 11.5,
                    z0: 0.5,
                    z1: 2.4,
                },
                Window {
                    u0: 13.8,
                    u1: 14.6,
                    z0: 1.6,
                    z1: 2.2,
                },
                window(17.0, 19.0),
            ],
        );
        // West exterior wall, x = -10 (u = y + 5). Outside on the left.
        w.line(
            [-10.0, -5.0],
            [-10.0, 5.0],
            &[
                (0.0, None, Some(KT)),
                (4.0, None, Some(CR)),
                (6.0, None, Some(PO1)),
            ],
            &[],
            &[window(4.4, 5.6)],
        );
        // East exterior wall, x = 10 (u = y + 5). Outside on the right.
        w.line(
            [10.0, -5.0],
            [10.0, 5.0],
            &[(0.0, Some(CR), None), (6.0, Some(LO), None)],
            &[],
            &[window(1.0, 3.0), window(4.5, 5.5)],
        );
        // Corridor north wall, y = 1 (u = x + 10): rooms on the left, corridor on the right.
        w.line(
            [-10.0, 1.0],
            [10.0, 1.0],
            &[
                (0.0, Some(PO1), Some(CR)),
                (3.5, Some(PO2_1), Some(CR)),
                (7.0, Some(PO2_2), Some(CR)),
                (10.5, Some(LO), Some(CR)),
            ],
            &[
                (1.4, 2.4),
                (4.8, 5.8),
                (8.3, 9.3),
                (12.0, 13.0),
                (17.0, 18.0),
            ],
            &[],
        );
        // Corridor south wall, y = -1, x in -10..6 (u = x + 10): corridor on the left.
        w.line(
            [-10.0, -1.0],
            [6.0, -1.0],
            &[
                (0.0, Some(CR), Some(KT)),
                (4.5, Some(CR), Some(PA)),
                (8.0, Some(CR), Some(ST)),
                (12.5, Some(CR), Some(TL)),
            ],
            &[(1.8, 2.8), (5.2, 7.2), (9.7, 10.9), (13.8, 14.8)],
            &[],
        );
        // Partitions between the north rooms (south→north, u = y - 1): west room on the left.
        for (x, west, east) in [(-6.5, PO1, PO2_1), (-3.0, PO2_1, PO2_2), (0.5, PO2_2, LO)] {
            w.line(
                [x, 1.0],
                [x, 5.0],
                &[(0.0, Some(west), Some(east))],
                &[],
                &[],
            );
        }
        // Partitions between the south rooms, and between the toilet and the corridor's hall.
        for (x, west, east) in [(-5.5, KT, PA), (-2.0, PA, ST), (2.5, ST, TL), (6.0, TL, CR)] {
            w.line(
                [x, -5.0],
                [x, -1.0],
                &[(0.0, Some(west), Some(east))],
                &[],
                &[],
            );
        }

        let bx = |x0: f64, y0: f64, x1: f64, y1: f64, height: f64, material: Material| Furniture {
            min: [x0, y0],
            max: [x1, y1],
            height,
            material,
        };
        let mut furniture = vec![
            // 1PO-A: desk under the window, a bookshelf, a cabinet.
            bx(-9.8, 4.2, -8.0, 4.9, 0.75, WOOD),
            bx(-9.95, 1.5, -9.55, 3.5, 1.9, BOOKS),
            bx(-7.4, 4.1, -6.6, 4.9, 1.1, GREY_METAL),
            // LO-A: three desk rows and tall shelves.
            bx(1.5, 3.2, 3.5, 4.0, 0.75, WOOD),
            bx(4.5, 3.2, 6.5, 4.0, 0.75, WOOD),
            bx(7.5, 3.2, 9.5, 4.0, 0.75, WOOD),
            bx(9.55, 1.4, 9.95, 4.6, 2.0, BOOKS),
            bx(0.6, 4.5, 1.4, 4.95, 1.3, GREY_METAL),
            // KT-A: counter, fridge, table.
            bx(-9.9, -4.9, -6.8, -4.3, 0.9, WHITE),
            bx(-6.4, -4.9, -5.6, -4.2, 1.8, GREY_METAL),
            bx(-9.8, -3.5, -9.0, -2.0, 0.75, WOOD),
            // PA-A: two printers and a paper shelf.
            bx(-5.3, -4.9, -4.4, -4.2, 1.0, WHITE),
            bx(-3.4, -4.9, -2.5, -4.2, 1.2, GREY_METAL),
            bx(-5.45, -3.8, -5.05, -1.6, 1.6, BOOKS),
            // TL-A: two cubicles and sinks.
            bx(2.6, -4.9, 3.6, -3.2, 2.0, CUBICLE),
            bx(4.6, -4.9, 5.9, -3.2, 2.0, CUBICLE),
            bx(5.4, -2.6, 5.9, -1.6, 0.85, WHITE),
            // CR-A: a cabinet and a plant in the hall, a dark locker against the corridor wall.
            bx(9.3, -4.5, 9.9, -2.5, 1.0, GREY_METAL),
            bx(6.3, -4.8, 6.8, -4.3, 1.3, GREEN),
            bx(-6.4, -0.95, -5.6, -0.75, 1.8, DARK),
        ];
        // The two-person offices: the same layout, translated — they look alike on purpose.
        for dx in [0.0, 3.5] {
            furniture.push(bx(-6.3 + dx, 4.2, -4.9 + dx, 4.9, 0.75, WOOD));
            furniture.push(bx(-4.6 + dx, 4.2, -3.2 + dx, 4.9, 0.75, WOOD));
            furniture.push(bx(-3.45 + dx, 1.6, -3.05 + dx, 3.6, 1.9, BOOKS));
        }
        // ST-A: a staircase rising eastwards.
        for k in 0..8 {
            let x0 = 0.2 + 0.27 * k as f64;
            furniture.push(bx(
                x0,
                -4.9,
                x0 + 0.27,
                -3.3,
                0.18 * (k + 1) as f64,
                CONCRETE,
            ));
        }

        let lamp = |x: f64, y: f64| Lamp {
            at: [x, y],
            half: 0.3,
        };
        let mut lamps: Vec<Lamp> = [-8.0, -5.0, -2.0, 1.0, 4.0, 7.0, 9.0]
            .into_iter()
            .map(|x| lamp(x, 0.0))
            .collect();
        lamps.extend(
            [
                (8.0, -3.0),
                (-8.2, 3.0),
                (-4.7, 3.0),
                (-1.2, 3.0),
                (2.5, 2.6),
                (5.5, 2.6),
                (8.5, 2.6),
                (-7.7, -3.0),
                (-3.7, -3.0),
                (0.2, -2.5),
                (4.2, -2.5),
            ]
            .map(|(x, y)| lamp(x, y)),
        );

        FloorPlan {
            bounds: [-10.0, -5.0, 10.0, 5.0],
            ceiling: CEILING,
            rooms,
            walls: w.walls,
            furniture,
            lamps,
        }
    }

    /// The index of the room containing (x, y), or `None` outside the building.
    /// Boundaries follow the crossing-number rule (a point on a shared edge belongs to exactly one room).
    pub fn room_at(&self, x: f64, y: f64) -> Option<usize> {
        self.rooms
            .iter()
            .position(|room| point_in_polygon(&room.polygon, x, y))
    }
}

/// Crossing-number point-in-polygon test (half-open edges, so shared edges are not counted twice).
pub fn point_in_polygon(poly: &[[f64; 2]], x: f64, y: f64) -> bool {
    let mut inside = false;
    let mut j = poly.len() - 1;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[j]);
        if (a[1] > y) != (b[1] > y) && x < (b[0] - a[0]) * (y - a[1]) / (b[1] - a[1]) + a[0] {
            inside = !inside;
        }
        j = i;
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area(poly: &[[f64; 2]]) -> f64 {
        let n = poly.len();
        (0..n)
            .map(|i| {
                let (a, b) = (poly[i], poly[(i + 1) % n]);
                a[0] * b[1] - b[0] * a[1]
            })
            .sum::<f64>()
            / 2.0
    }

    #[test]
    fn rooms_partition_the_building() {
        let plan = FloorPlan::freiburg_a();
        let total: f64 = plan.rooms.iter().map(|r| area(&r.polygon)).sum();
        assert!((total - 200.0).abs() < 1e-9, "room areas sum to {total}");
        assert!(
            plan.rooms.iter().all(|r| area(&r.polygon) > 0.0),
            "counter-clockwise"
        );
        // A grid of probe points each lies in exactly one room.
        for i in 0..200 {
            for j in 0..100 {
                let (x, y) = (
                    -9.95 + 0.1 * i as f64 + 0.003,
                    -4.95 + 0.1 * j as f64 + 0.003,
                );
                let n = plan
                    .rooms
                    .iter()
                    .filter(|r| point_in_polygon(&r.polygon, x, y))
                    .count();
                assert_eq!(n, 1, "({x}, {y})");
            }
        }
    }

    #[test]
    fn labels_are_the_nine_freiburg_rooms() {
        let plan = FloorPlan::freiburg_a();
        let labels: Vec<&str> = plan.rooms.iter().map(|r| r.label.as_str()).collect();
        assert_eq!(labels, crate::cold::FREIBURG_A_ROOMS);
        assert_eq!(plan.room_at(0.0, 0.0), Some(CR));
        assert_eq!(
            plan.room_at(8.0, -3.0),
            Some(CR),
            "the L-shaped corridor's hall"
        );
        assert_eq!(plan.room_at(-8.0, 3.0), Some(PO1));
        assert_eq!(plan.room_at(11.0, 0.0), None);
    }

    #[test]
    fn doors_leave_openings_with_lintels() {
        let plan = FloorPlan::freiburg_a();
        let lintels = plan.walls.iter().filter(|w| w.z0 > 0.0).count();
        assert_eq!(
            lintels, 9,
            "one door per room off the corridor, two for LO-A, none for TL-A's hall side"
        );
    }
}
