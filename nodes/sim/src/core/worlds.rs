//! Worlds: a map plus the start pose, an optional goal and named landmarks; the shipped
//! (built-in) worlds and their deterministic generators.
//!
//! The built-in worlds live in `configs/worlds/<name>.yaml` + `.pgm` (Nav2 format) and are
//! embedded in the binary, so [`World::builtin`] works from any directory. They are the
//! output of [`generate`]; a test regenerates them and fails if the committed files differ.
//! To regenerate after changing a generator, run the test with `AIFNAV_WRITE_WORLDS=1`.
//!
//! All generated worlds use 0.05 m cells, origin yaw 0, and put the floor's lower-left
//! corner at map (0, 0): outer walls 0.2 m thick, then 0.2 m of unknown margin.
//!
//! | name | floor | content |
//! |---|---|---|
//! | `warehouse` | 20 × 14 m (280 m²) | 4 rows × 2 blocks of double-sided racks, 1.5 m aisles, a 2.4 m cross aisle, a loading area with two pillars, an office with a door, a rack along the back wall |
//! | `house` | 12 × 9 m | living room, kitchen (open to the living room), hallway, two bedrooms, bathroom, doors 0.8–1.0 m, some furniture |
//! | `mini_warehouse` | 6 × 6 m (36 m²) | 3 racks, 0.9 m aisles; the movable box ([`mini_warehouse_box`]) is a scenario obstacle, not in the map |
//! | `tolman` | 12.5 × 14 m | Tolman & Honzik (1930) maze as 1 m corridors in solid rock: start box at the bottom, goal box at the top; Route 1 straight up (11.75 m), Route 2 leaves it at junction 1 and rejoins at junction 2 (18.75 m), Route 3 leaves at junction 1 and enters the goal box from the side (24.75 m). Block A (landmark `block_a`, [`tolman_block_a`]) cuts Route 1 only; block B (`block_b`, [`tolman_block_b`]) cuts Routes 1 and 2. |

use crate::core::coverage::cspace;
use crate::core::geom::{BoxObstacle, Pose2};
use crate::core::map::{
    CellState, LoadedMap, MapError, MapExtras, MapMeta, OccupancyGrid, load_map_from_memory,
};
use std::collections::BTreeMap;
use std::f64::consts::FRAC_PI_2;

/// Names of the built-in worlds.
pub const BUILTIN_WORLDS: [&str; 4] = ["warehouse", "house", "mini_warehouse", "tolman"];

struct Embedded {
    name: &'static str,
    yaml: &'static str,
    pgm: &'static [u8],
}

const EMBEDDED: [Embedded; 4] = [
    Embedded {
        name: "warehouse",
        yaml: include_str!("../../../../configs/worlds/warehouse.yaml"),
        pgm: include_bytes!("../../../../configs/worlds/warehouse.pgm"),
    },
    Embedded {
        name: "house",
        yaml: include_str!("../../../../configs/worlds/house.yaml"),
        pgm: include_bytes!("../../../../configs/worlds/house.pgm"),
    },
    Embedded {
        name: "mini_warehouse",
        yaml: include_str!("../../../../configs/worlds/mini_warehouse.yaml"),
        pgm: include_bytes!("../../../../configs/worlds/mini_warehouse.pgm"),
    },
    Embedded {
        name: "tolman",
        yaml: include_str!("../../../../configs/worlds/tolman.yaml"),
        pgm: include_bytes!("../../../../configs/worlds/tolman.pgm"),
    },
];

/// Clearance used to choose a start pose for maps that do not name one, metres.
pub const DEFAULT_START_CLEARANCE: f64 = 0.3;

/// A map with the poses a run needs.
#[derive(Debug, Clone)]
pub struct World {
    /// Built-in name, or the YAML's file stem.
    pub name: String,
    /// Where it came from: `builtin:<name>` or the YAML path.
    pub source: String,
    pub grid: OccupancyGrid,
    /// The YAML's content (thresholds, mode, ...).
    pub meta: Option<MapMeta>,
    /// The robot's start pose in the map frame (`start_pose`, else [`default_start`]).
    pub start: Pose2,
    /// `goal_pose`, if the map names one.
    pub goal: Option<Pose2>,
    /// Named poses (`landmarks`).
    pub landmarks: BTreeMap<String, Pose2>,
}

impl World {
    /// A shipped world by name (see [`BUILTIN_WORLDS`]).
    pub fn builtin(name: &str) -> Result<World, MapError> {
        let e = EMBEDDED
            .iter()
            .find(|e| e.name == name)
            .ok_or_else(|| MapError::UnknownWorld {
                name: name.to_string(),
                available: BUILTIN_WORLDS.join(", "),
            })?;
        let source = format!("builtin:{name}");
        let loaded = load_map_from_memory(e.yaml, e.pgm, &source)?;
        Ok(World::from_loaded(name, source, loaded))
    }

    /// From a loaded map; the start is `start_pose` or [`default_start`].
    pub fn from_loaded(name: &str, source: String, loaded: LoadedMap) -> World {
        let LoadedMap { meta, grid } = loaded;
        let start = meta
            .extras
            .start_pose
            .unwrap_or_else(|| default_start(&grid));
        World {
            name: name.to_string(),
            source,
            goal: meta.extras.goal_pose,
            landmarks: meta.extras.landmarks.clone(),
            meta: Some(meta),
            grid,
            start,
        }
    }

    /// From a grid built in code.
    pub fn from_grid(name: &str, grid: OccupancyGrid, start: Pose2) -> World {
        World {
            name: name.to_string(),
            source: format!("grid:{name}"),
            grid,
            meta: None,
            start,
            goal: None,
            landmarks: BTreeMap::new(),
        }
    }

    /// The same world with another start pose.
    pub fn with_start(mut self, start: Pose2) -> World {
        self.start = start;
        self
    }

    /// A named landmark pose.
    pub fn landmark(&self, name: &str) -> Option<Pose2> {
        self.landmarks.get(name).copied()
    }
}

/// A start pose for a map that names none: the cell with [`DEFAULT_START_CLEARANCE`]
/// nearest to the centroid of the free cells (ties: lowest index), yaw 0. Falls back to the
/// centre of the grid if no cell has that clearance.
pub fn default_start(grid: &OccupancyGrid) -> Pose2 {
    let cs = cspace(grid, DEFAULT_START_CLEARANCE);
    let w = grid.width();
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
    for (i, c) in grid.cells().iter().enumerate() {
        if *c == CellState::Free {
            sx += (i % w) as f64;
            sy += (i / w) as f64;
            n += 1;
        }
    }
    let best = if n > 0 {
        let (mx, my) = (sx / n as f64, sy / n as f64);
        cs.iter()
            .enumerate()
            .filter(|(_, ok)| **ok)
            .map(|(i, _)| {
                let (ix, iy) = ((i % w) as f64, (i / w) as f64);
                (i, (ix - mx).powi(2) + (iy - my).powi(2))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
            .map(|(i, _)| i)
    } else {
        None
    };
    let (x, y) = match best {
        Some(i) => grid.cell_center(i % w, i / w),
        None => grid.grid_to_world(grid.width() as f64 / 2.0, grid.height() as f64 / 2.0),
    };
    Pose2::new(x, y, 0.0)
}

// ---------------------------------------------------------------------------------------
// Scenario obstacles of the built-in worlds
// ---------------------------------------------------------------------------------------

/// The movable box of `mini_warehouse` (landmark `movable_box`): 1.0 × 0.6 m, 0.8 m tall,
/// it closes the right-hand side aisle when placed there.
pub fn mini_warehouse_box() -> BoxObstacle {
    BoxObstacle::new(5.4, 3.3, 0.0, 1.0, 0.6).with_height(0.8)
}

/// Tolman maze block A (landmark `block_a`): closes Route 1 between junctions 1 and 2.
pub fn tolman_block_a() -> BoxObstacle {
    BoxObstacle::new(5.0, 5.5, 0.0, 1.2, 0.3)
}

/// Tolman maze block B (landmark `block_b`): closes the segment shared by Routes 1 and 2,
/// between junction 2 and the goal box.
pub fn tolman_block_b() -> BoxObstacle {
    BoxObstacle::new(5.0, 9.75, 0.0, 1.2, 0.3)
}

// ---------------------------------------------------------------------------------------
// Generators
// ---------------------------------------------------------------------------------------

/// Cell size of the generated worlds, metres.
pub const GEN_RESOLUTION: f64 = 0.05;
const WALL: f64 = 0.2;
const PAD: f64 = 0.4; // wall + unknown margin

/// A generated world: grid + YAML extensions.
#[derive(Debug, Clone)]
pub struct GeneratedWorld {
    pub name: &'static str,
    pub grid: OccupancyGrid,
    pub extras: MapExtras,
}

impl GeneratedWorld {
    /// The YAML text, as committed.
    pub fn yaml(&self) -> String {
        self.grid
            .to_yaml(&format!("{}.pgm", self.name), &self.extras)
    }
    /// The PGM bytes, as committed.
    pub fn pgm(&self) -> Vec<u8> {
        self.grid.to_pgm()
    }
}

/// Rasteriser in floor coordinates (metres, floor's lower-left corner at 0, 0).
struct Canvas {
    w: usize,
    h: usize,
    cells: Vec<CellState>,
}

impl Canvas {
    fn new(floor_w: f64, floor_h: f64) -> Canvas {
        // PAD on each side of the floor
        let w = Self::c(floor_w + PAD) as usize;
        let h = Self::c(floor_h + PAD) as usize;
        Canvas {
            w,
            h,
            cells: vec![CellState::Unknown; w * h],
        }
    }

    /// Floor metres → cell index (cells are aligned to multiples of the resolution).
    fn c(m: f64) -> i64 {
        ((m + PAD) / GEN_RESOLUTION).round() as i64
    }

    /// Fills the cells of [x0, x1) × [y0, y1) (metres).
    fn rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, s: CellState) {
        let (cx0, cx1) = (Self::c(x0).max(0), Self::c(x1).min(self.w as i64));
        let (cy0, cy1) = (Self::c(y0).max(0), Self::c(y1).min(self.h as i64));
        for iy in cy0..cy1 {
            for ix in cx0..cx1 {
                self.cells[iy as usize * self.w + ix as usize] = s;
            }
        }
    }

    fn wall(&mut self, x0: f64, y0: f64, x1: f64, y1: f64) {
        self.rect(x0, y0, x1, y1, CellState::Occupied);
    }

    fn free(&mut self, x0: f64, y0: f64, x1: f64, y1: f64) {
        self.rect(x0, y0, x1, y1, CellState::Free);
    }

    /// Outer walls around a free floor of `w` × `h`.
    fn building(&mut self, w: f64, h: f64) {
        self.wall(-WALL, -WALL, w + WALL, h + WALL);
        self.free(0.0, 0.0, w, h);
    }

    fn into_grid(self) -> OccupancyGrid {
        let data = self.cells.iter().map(|c| c.occupancy()).collect();
        OccupancyGrid::from_data(
            self.w,
            self.h,
            GEN_RESOLUTION,
            Pose2::new(-PAD, -PAD, 0.0),
            data,
        )
        .expect("generated grid is valid")
    }
}

fn extras(start: Pose2, goal: Option<Pose2>, landmarks: &[(&str, f64, f64, f64)]) -> MapExtras {
    MapExtras {
        start_pose: Some(start),
        goal_pose: goal,
        landmarks: landmarks
            .iter()
            .map(|&(n, x, y, yaw)| (n.to_string(), Pose2::new(x, y, yaw)))
            .collect(),
    }
}

fn gen_warehouse() -> GeneratedWorld {
    let (w, h) = (20.0, 14.0);
    let mut c = Canvas::new(w, h);
    c.building(w, h);
    // double-sided racks, 0.8 m deep, 1.5 m aisles, two blocks around a 2.4 m cross aisle
    for y0 in [3.5, 5.8, 8.1, 10.4] {
        c.wall(2.0, y0, 8.8, y0 + 0.8);
        c.wall(11.2, y0, 18.0, y0 + 0.8);
    }
    // single-sided rack along the back wall
    c.wall(2.0, 13.2, 18.0, h);
    // office in the lower-right corner, door on its west side
    c.wall(15.5, 0.0, 15.65, 2.95);
    c.wall(15.5, 2.8, w, 2.95);
    c.free(15.5, 0.8, 15.65, 1.8);
    // pillars in the loading area
    for x in [5.0, 10.0] {
        c.wall(x - 0.2, 1.6, x + 0.2, 2.0);
    }
    GeneratedWorld {
        name: "warehouse",
        grid: c.into_grid(),
        extras: extras(
            Pose2::new(1.0, 1.2, 0.0),
            Some(Pose2::new(17.8, 1.4, 0.0)),
            &[
                ("loading_area", 7.5, 1.0, 0.0),
                ("office", 17.8, 1.4, 0.0),
                ("cross_aisle", 10.0, 7.45, FRAC_PI_2),
                ("back_aisle", 10.0, 12.3, 0.0),
                ("aisle_west_1", 5.4, 5.05, 0.0),
                ("aisle_east_1", 14.6, 5.05, 0.0),
            ],
        ),
    }
}

fn gen_house() -> GeneratedWorld {
    let (w, h) = (12.0, 9.0);
    let mut c = Canvas::new(w, h);
    c.building(w, h);
    // wall between the living room / kitchen and the hallway, with two doors
    c.wall(0.0, 4.0, w, 4.15);
    c.free(3.0, 4.0, 4.0, 4.15);
    c.free(9.0, 4.0, 10.0, 4.15);
    // wall between the hallway and the bedrooms / bathroom, with three doors
    c.wall(0.0, 5.4, w, 5.55);
    c.free(1.5, 5.4, 2.4, 5.55);
    c.free(5.3, 5.4, 6.1, 5.55);
    c.free(8.6, 5.4, 9.5, 5.55);
    // living room | kitchen, with a wide opening
    c.wall(7.0, 0.0, 7.15, 4.0);
    c.free(7.0, 1.2, 7.15, 2.4);
    // bedroom 1 | bathroom | bedroom 2
    c.wall(4.5, 5.55, 4.65, h);
    c.wall(7.0, 5.55, 7.15, h);
    // furniture
    c.wall(1.0, 0.3, 3.0, 1.1); // sofa
    c.wall(4.5, 2.0, 5.5, 2.8); // dining table
    c.wall(9.0, 1.5, 10.8, 2.3); // kitchen island
    c.wall(11.4, 0.0, w, 3.0); // kitchen counter
    c.wall(0.0, 7.0, 1.6, h); // bed 1
    c.wall(10.0, 7.0, w, h); // bed 2
    c.wall(7.15, 7.5, 7.75, h); // wardrobe
    c.wall(4.65, 7.6, 5.4, h); // bath tub
    GeneratedWorld {
        name: "house",
        grid: c.into_grid(),
        extras: extras(
            Pose2::new(0.8, 4.8, 0.0),
            Some(Pose2::new(8.8, 6.6, 0.0)),
            &[
                ("hallway", 6.0, 4.8, 0.0),
                ("living_room", 2.5, 2.5, 0.0),
                ("kitchen", 8.5, 3.2, 0.0),
                ("bedroom_1", 2.8, 6.8, 0.0),
                ("bathroom", 6.0, 6.5, 0.0),
                ("bedroom_2", 8.8, 6.6, 0.0),
            ],
        ),
    }
}

fn gen_mini_warehouse() -> GeneratedWorld {
    let (w, h) = (6.0, 6.0);
    let mut c = Canvas::new(w, h);
    c.building(w, h);
    for y0 in [1.5, 3.0, 4.5] {
        c.wall(1.2, y0, 4.8, y0 + 0.6);
    }
    let b = mini_warehouse_box().pose;
    GeneratedWorld {
        name: "mini_warehouse",
        grid: c.into_grid(),
        extras: extras(
            Pose2::new(3.0, 0.75, FRAC_PI_2),
            Some(Pose2::new(3.0, 5.55, 0.0)),
            &[
                ("movable_box", b.x, b.y, b.yaw),
                ("aisle_1", 3.0, 2.55, 0.0),
                ("aisle_2", 3.0, 4.05, 0.0),
                ("top_aisle", 3.0, 5.55, 0.0),
            ],
        ),
    }
}

fn gen_tolman() -> GeneratedWorld {
    let (w, h) = (12.5, 14.0);
    let mut c = Canvas::new(w, h);
    // solid everywhere inside the outer wall, then carve corridors
    c.wall(-WALL, -WALL, w + WALL, h + WALL);
    c.free(4.0, 0.0, 6.0, 1.5); // start box
    c.free(4.5, 1.5, 5.5, 11.5); // Route 1: the central alley
    c.free(3.5, 11.5, 6.5, 13.5); // goal box
    // Route 2: left at junction 1, up, back right to junction 2
    c.free(1.0, 3.0, 5.5, 4.0);
    c.free(1.0, 3.0, 2.0, 8.0);
    c.free(1.0, 7.0, 5.5, 8.0);
    // Route 3: right at junction 1, up the far side, into the goal box from the right
    c.free(4.5, 3.0, 12.0, 4.0);
    c.free(11.0, 3.0, 12.0, 13.0);
    c.free(6.0, 12.0, 12.0, 13.0);
    let (a, b) = (tolman_block_a().pose, tolman_block_b().pose);
    GeneratedWorld {
        name: "tolman",
        grid: c.into_grid(),
        extras: extras(
            Pose2::new(5.0, 0.75, FRAC_PI_2),
            Some(Pose2::new(5.0, 12.5, FRAC_PI_2)),
            &[
                ("junction_1", 5.0, 3.5, FRAC_PI_2),
                ("junction_2", 5.0, 7.5, FRAC_PI_2),
                ("block_a", a.x, a.y, a.yaw),
                ("block_b", b.x, b.y, b.yaw),
                ("route_2_corner", 1.5, 5.5, FRAC_PI_2),
                ("route_3_corner", 11.5, 8.0, FRAC_PI_2),
            ],
        ),
    }
}

/// The sides a [`generate_warehouse`] floor may have, metres.
pub const WAREHOUSE_SIDES: std::ops::RangeInclusive<f64> = 20.0..=200.0;

/// A warehouse floor of any size: what `aifnav world generate warehouse` writes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WarehouseSpec {
    /// Floor width (x), metres.
    pub width: f64,
    /// Floor depth (y), metres.
    pub height: f64,
    /// Seed of the layout's variations (aisle widths, block widths, passages through
    /// racks, pallets); the same seed and size give the same map, byte for byte.
    pub seed: u64,
}

/// Why a warehouse could not be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GenerateError {
    /// A side outside [`WAREHOUSE_SIDES`] (or not a number).
    #[error(
        "a warehouse of {width} × {height} m: each side must be between {} and {} m",
        WAREHOUSE_SIDES.start(),
        WAREHOUSE_SIDES.end()
    )]
    Size { width: f64, height: f64 },
}

/// Generates a warehouse of `spec.width` × `spec.height` m (0.05 m cells, the floor's
/// lower-left corner at (0, 0), outer walls as the built-in worlds'): a loading area
/// 4 m deep along the south wall with pillars every 10 m and some pallets, an office
/// in the south-east corner with a door, then blocks of racks 0.8 m deep running east
/// to west, separated by 2.4 m cross aisles (north to south), in bands separated by
/// 3 m main aisles, with a 1.5 m aisle along the north wall and a 2 m one along each
/// side wall. Each block's aisle width (1.5, 1.8 or 2.1 m) and width (12–20 m), the
/// occasional 1.2 m passage through a rack and the pallets come from `spec.seed`; most
/// aisles look alike. Start pose in the loading area's west end, goal in the office.
pub fn generate_warehouse(spec: &WarehouseSpec) -> Result<GeneratedMap, GenerateError> {
    use rand::{Rng, SeedableRng};
    let (w, h) = (spec.width, spec.height);
    if !(WAREHOUSE_SIDES.contains(&w) && WAREHOUSE_SIDES.contains(&h)) {
        return Err(GenerateError::Size {
            width: w,
            height: h,
        });
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(spec.seed);
    let mut c = Canvas::new(w, h);
    c.building(w, h);
    // Loading area (y < 4): pillars every 10 m, pallets (1.2 × 0.8 m) here and there.
    let mut x = 10.0;
    while x < w - 8.0 {
        c.wall(x - 0.2, 2.6, x + 0.2, 3.0);
        x += 10.0;
    }
    let pallets = (w / 12.0).round() as usize;
    for _ in 0..pallets {
        let px = rng.random_range(4.0..(w - 10.0));
        let py = rng.random_range(0.6..1.6);
        c.wall(px, py, px + 1.2, py + 0.8);
    }
    // Office in the south-east corner, door on its west side.
    let (ox, oy) = (w - 6.0, 4.0);
    c.wall(ox, 0.0, ox + 0.15, oy);
    c.wall(ox, oy - 0.15, w, oy);
    c.free(ox, 1.2, ox + 0.15, 2.2);
    // Racks: bands of blocks between y = 5 and the 1.5 m aisle along the north wall.
    let (y_lo, y_hi) = (5.0, h - 1.5);
    let bands = ((y_hi - y_lo) / 30.0).ceil().max(1.0) as usize;
    let band_h = (y_hi - y_lo - 3.0 * (bands as f64 - 1.0)) / bands as f64;
    for b in 0..bands {
        let band_y0 = y_lo + b as f64 * (band_h + 3.0);
        let band_y1 = band_y0 + band_h;
        let mut bx = 2.0;
        while bx < w - 2.0 - 6.0 {
            let block_w = rng.random_range(12.0..20.0f64).min(w - 2.0 - bx);
            let aisle = [1.5, 1.8, 2.1][rng.random_range(0..3usize)];
            let mut y = band_y0;
            while y + 0.8 <= band_y1 {
                // Now and then a passage through the rack.
                if rng.random_bool(0.15) && block_w > 6.0 {
                    let gx = rng.random_range((bx + 1.5)..(bx + block_w - 2.7));
                    c.wall(bx, y, gx, y + 0.8);
                    c.wall(gx + 1.2, y, bx + block_w, y + 0.8);
                } else {
                    c.wall(bx, y, bx + block_w, y + 0.8);
                }
                y += 0.8 + aisle;
            }
            bx += block_w + 2.4;
        }
    }
    let start = Pose2::new(1.0, 1.2, 0.0);
    let goal = Pose2::new(w - 3.0, 2.0, 0.0);
    let mut extras = extras(start, Some(goal), &[("office", w - 3.0, 2.0, 0.0)]);
    extras
        .landmarks
        .insert("loading_area".into(), Pose2::new(w / 2.0, 1.0, 0.0));
    Ok(GeneratedMap {
        grid: c.into_grid(),
        extras,
    })
}

/// A generated map: grid and YAML extensions (start, goal, landmarks).
#[derive(Debug, Clone)]
pub struct GeneratedMap {
    pub grid: OccupancyGrid,
    pub extras: MapExtras,
}

/// Generates a built-in world by name.
pub fn generate(name: &str) -> Option<GeneratedWorld> {
    match name {
        "warehouse" => Some(gen_warehouse()),
        "house" => Some(gen_house()),
        "mini_warehouse" => Some(gen_mini_warehouse()),
        "tolman" => Some(gen_tolman()),
        _ => None,
    }
}

/// Generates every built-in world, in [`BUILTIN_WORLDS`] order.
pub fn generate_all() -> Vec<GeneratedWorld> {
    BUILTIN_WORLDS
        .iter()
        .map(|n| generate(n).expect("every built-in has a generator"))
        .collect()
}
