//! A discrete rooms environment: a grid of rooms read from a plain-text layout, one
//! character per room, rooms side by side (4-neighbours) joined by a door.
//!
//! | char | meaning |
//! |---|---|
//! | `#` | no room |
//! | `S` | start |
//! | `G` | goal (red floor) |
//! | `A`, `B` | rooms blocked in the conditions `block_a` / `block_b` |
//! | `1` `2` `3` | rooms that belong to that route only |
//! | `.` | any other room |
//!
//! The agent observes the colour of the room it is in (red for the goal, otherwise a
//! small palette chosen by a deterministic rule, so some rooms look alike) and, per
//! heading, the free distance along the row or column of open doors (a blocked room's
//! door looks open: a block is seen only by trying it). Its odometry is its own dead
//! reckoning of the moves it made; a kidnapping is not announced.

use std::fmt;

/// Observation id of the goal's red floor.
pub const RED: u32 = 0;
/// Number of non-red colours rooms are painted with.
pub const PALETTE: u32 = 6;

/// What a room is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Room {
    Start,
    Goal,
    BlockA,
    BlockB,
    Route(u8),
    Plain,
}

/// A layout parse error, naming the line and column.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LayoutError {
    #[error(
        "line {line}, column {column}: unknown room character {ch:?} (expected one of # S G A B 1 2 3 .)"
    )]
    UnknownChar {
        line: usize,
        column: usize,
        ch: char,
    },
    #[error("the layout needs exactly one start `S`, found {0}")]
    Start(usize),
    #[error("the layout needs exactly one goal `G`, found {0}")]
    Goal(usize),
    #[error("the layout is empty")]
    Empty,
    #[error("the layout is too large ({rows} x {cols}; at most 256 x 256)")]
    TooLarge { rows: usize, cols: usize },
}

/// The maze layout.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    rows: usize,
    cols: usize,
    cells: Vec<Option<Room>>,
    start: (usize, usize),
    goal: (usize, usize),
}

/// Which blocks are in place.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Condition {
    None,
    BlockA,
    BlockB,
}

impl Condition {
    pub const ALL: [Condition; 3] = [Condition::None, Condition::BlockA, Condition::BlockB];
    pub fn name(self) -> &'static str {
        match self {
            Condition::None => "none",
            Condition::BlockA => "block_a",
            Condition::BlockB => "block_b",
        }
    }
}

impl fmt::Display for Condition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Heading k of 4: east, north, west, south (row 0 is the top, north).
const STEPS: [(isize, isize); 4] = [(0, 1), (-1, 0), (0, -1), (1, 0)];

impl Layout {
    pub fn parse(text: &str) -> Result<Self, LayoutError> {
        let lines: Vec<&str> = text
            .lines()
            .map(|l| l.trim_end())
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .skip_while(|l| l.is_empty())
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect();
        if lines.is_empty() {
            return Err(LayoutError::Empty);
        }
        let rows = lines.len();
        let cols = lines.iter().map(|l| l.chars().count()).max().unwrap_or(0);
        if rows > 256 || cols > 256 {
            return Err(LayoutError::TooLarge { rows, cols });
        }
        let mut cells = vec![None; rows * cols];
        let (mut starts, mut goals) = (Vec::new(), Vec::new());
        for (r, line) in lines.iter().enumerate() {
            for (c, ch) in line.chars().enumerate() {
                let room = match ch {
                    '#' | ' ' => None,
                    'S' => Some(Room::Start),
                    'G' => Some(Room::Goal),
                    'A' => Some(Room::BlockA),
                    'B' => Some(Room::BlockB),
                    '1' | '2' | '3' => Some(Room::Route(ch as u8 - b'0')),
                    '.' => Some(Room::Plain),
                    _ => {
                        return Err(LayoutError::UnknownChar {
                            line: r + 1,
                            column: c + 1,
                            ch,
                        });
                    }
                };
                match room {
                    Some(Room::Start) => starts.push((r, c)),
                    Some(Room::Goal) => goals.push((r, c)),
                    _ => {}
                }
                cells[r * cols + c] = room;
            }
        }
        if starts.len() != 1 {
            return Err(LayoutError::Start(starts.len()));
        }
        if goals.len() != 1 {
            return Err(LayoutError::Goal(goals.len()));
        }
        Ok(Self {
            rows,
            cols,
            cells,
            start: starts[0],
            goal: goals[0],
        })
    }

    pub fn room(&self, r: usize, c: usize) -> Option<Room> {
        if r < self.rows && c < self.cols {
            self.cells[r * self.cols + c]
        } else {
            None
        }
    }

    pub fn start(&self) -> (usize, usize) {
        self.start
    }
    pub fn goal(&self) -> (usize, usize) {
        self.goal
    }
    pub fn rooms(&self) -> usize {
        self.cells.iter().filter(|c| c.is_some()).count()
    }

    /// The neighbouring room in heading `k` (0 E, 1 N, 2 W, 3 S), if a door leads there.
    pub fn neighbour(&self, (r, c): (usize, usize), k: usize) -> Option<(usize, usize)> {
        let (dr, dc) = STEPS[k % 4];
        let nr = r.checked_add_signed(dr)?;
        let nc = c.checked_add_signed(dc)?;
        self.room(nr, nc).map(|_| (nr, nc))
    }

    /// Is the room closed in this condition?
    pub fn blocked(&self, cell: (usize, usize), cond: Condition) -> bool {
        matches!(
            (self.room(cell.0, cell.1), cond),
            (Some(Room::BlockA), Condition::BlockA) | (Some(Room::BlockB), Condition::BlockB)
        )
    }

    /// The colour seen in a room: red for the goal, else a palette colour by a fixed
    /// hash of the position (so some rooms look alike).
    pub fn colour(&self, (r, c): (usize, usize)) -> u32 {
        if (r, c) == self.goal {
            return RED;
        }
        let h = (r as u32).wrapping_mul(73_856_093) ^ (c as u32).wrapping_mul(19_349_663);
        1 + (h.wrapping_mul(2_654_435_761) >> 16) % PALETTE
    }

    /// Free distance in heading `k`: half a room plus one room per open door in a row
    /// (blocks look open).
    pub fn free_distance(&self, cell: (usize, usize), k: usize) -> f64 {
        let mut d = 0.5;
        let mut cur = cell;
        while let Some(n) = self.neighbour(cur, k) {
            d += 1.0;
            cur = n;
        }
        d
    }
}

/// The environment: the layout, the condition, and where the agent really is.
#[derive(Debug, Clone)]
pub struct RoomsEnv {
    pub layout: Layout,
    pub condition: Condition,
    pub position: (usize, usize),
}

/// What one move did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveResult {
    pub reached: bool,
    /// Dead-reckoned displacement (x east, y north), rooms.
    pub delta: [f64; 2],
}

impl RoomsEnv {
    pub fn new(layout: Layout, condition: Condition) -> Self {
        let position = layout.start();
        Self {
            layout,
            condition,
            position,
        }
    }

    /// Tries to move one room in heading `k` (0 E, 1 N, 2 W, 3 S).
    pub fn try_move(&mut self, k: usize) -> MoveResult {
        match self.layout.neighbour(self.position, k) {
            Some(n) if !self.layout.blocked(n, self.condition) => {
                self.position = n;
                let (dr, dc) = STEPS[k];
                MoveResult {
                    reached: true,
                    delta: [dc as f64, -dr as f64],
                }
            }
            _ => MoveResult {
                reached: false,
                delta: [0.0, 0.0],
            },
        }
    }

    /// Teleports the agent (no notice is given to it).
    pub fn teleport(&mut self, cell: (usize, usize)) {
        self.position = cell;
    }

    pub fn observation(&self) -> u32 {
        self.layout.colour(self.position)
    }

    pub fn free_distances(&self) -> [f64; 4] {
        std::array::from_fn(|k| self.layout.free_distance(self.position, k))
    }

    pub fn room(&self) -> Room {
        self.layout
            .room(self.position.0, self.position.1)
            .expect("the agent is always in a room")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = "#G#\n#A#\n.S.\n";

    #[test]
    fn parse_and_move() {
        let l = Layout::parse(TINY).unwrap();
        assert_eq!(l.start(), (2, 1));
        assert_eq!(l.goal(), (0, 1));
        assert_eq!(l.rooms(), 5);
        let mut env = RoomsEnv::new(l.clone(), Condition::BlockA);
        assert_eq!(env.free_distances(), [1.5, 2.5, 1.5, 0.5]);
        let r = env.try_move(1);
        assert!(!r.reached, "A is blocked");
        assert_eq!(env.position, (2, 1));
        let mut env = RoomsEnv::new(l, Condition::None);
        let r = env.try_move(1);
        assert!(r.reached);
        assert_eq!(r.delta, [0.0, 1.0]);
        assert!(!env.try_move(0).reached, "no room east of A");
        env.try_move(1);
        assert_eq!(env.observation(), RED);
    }

    #[test]
    fn layout_errors_name_the_place() {
        let e = Layout::parse("#G#\n#x#\n#S#").unwrap_err();
        assert_eq!(
            e,
            LayoutError::UnknownChar {
                line: 2,
                column: 2,
                ch: 'x'
            }
        );
        assert!(e.to_string().contains("line 2, column 2"));
        assert_eq!(
            Layout::parse("#G#\n#.#").unwrap_err(),
            LayoutError::Start(0)
        );
        assert_eq!(Layout::parse("SG\nG.").unwrap_err(), LayoutError::Goal(2));
        assert_eq!(Layout::parse("\n\n").unwrap_err(), LayoutError::Empty);
    }
}
