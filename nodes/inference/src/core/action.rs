//! The action space: `n` headings (heading k points at k·2π/n in the odometry frame,
//! counter-clockwise, 0 = +x) plus STAY.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// One action of the agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Action {
    /// Move towards the neighbour in heading `k`.
    Heading(u16),
    /// Stay where it is.
    Stay,
}

impl Action {
    /// Dense index: headings are `0..n`, STAY is `n`.
    pub fn index(self, n_headings: usize) -> usize {
        match self {
            Action::Heading(k) => k as usize,
            Action::Stay => n_headings,
        }
    }

    /// Inverse of [`Action::index`].
    pub fn from_index(i: usize, n_headings: usize) -> Action {
        if i >= n_headings {
            Action::Stay
        } else {
            Action::Heading(i as u16)
        }
    }

    /// `reverse(k) = (k + n/2) mod n`; STAY is its own reverse.
    pub fn reverse(self, n_headings: usize) -> Action {
        match self {
            Action::Heading(k) => {
                Action::Heading(((k as usize + n_headings / 2) % n_headings) as u16)
            }
            Action::Stay => Action::Stay,
        }
    }

    /// The heading index, or `None` for STAY.
    pub fn heading(self) -> Option<usize> {
        match self {
            Action::Heading(k) => Some(k as usize),
            Action::Stay => None,
        }
    }
}

/// Unit vectors of the headings.
#[derive(Debug, Clone)]
pub(crate) struct Headings {
    units: Vec<Vector2<f64>>,
}

impl Headings {
    pub fn new(n: usize) -> Self {
        let units = (0..n)
            .map(|k| {
                let a = k as f64 * std::f64::consts::TAU / n as f64;
                Vector2::new(a.cos(), a.sin())
            })
            .collect();
        Self { units }
    }

    pub fn len(&self) -> usize {
        self.units.len()
    }

    /// Unit vector of heading `k`.
    pub fn unit(&self, k: usize) -> Vector2<f64> {
        self.units[k]
    }

    /// The heading whose sector contains the direction of `delta` (None if `delta` is ~0).
    pub fn of(&self, delta: Vector2<f64>) -> Option<usize> {
        if delta.norm_squared() < 1e-12 {
            return None;
        }
        let n = self.units.len() as f64;
        let a = delta.y.atan2(delta.x).rem_euclid(std::f64::consts::TAU);
        Some(((a / std::f64::consts::TAU * n).round() as usize) % self.units.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reverse_and_index() {
        assert_eq!(Action::Heading(0).reverse(12), Action::Heading(6));
        assert_eq!(Action::Heading(9).reverse(12), Action::Heading(3));
        assert_eq!(Action::Stay.reverse(12), Action::Stay);
        for i in 0..=12 {
            assert_eq!(Action::from_index(i, 12).index(12), i);
        }
    }

    #[test]
    fn heading_of_direction() {
        let h = Headings::new(12);
        assert_eq!(h.of(Vector2::new(1.0, 0.0)), Some(0));
        assert_eq!(h.of(Vector2::new(0.0, 1.0)), Some(3));
        assert_eq!(h.of(Vector2::new(-1.0, -0.01)), Some(6));
        assert_eq!(h.of(Vector2::new(0.0, -1.0)), Some(9));
        assert_eq!(h.of(Vector2::new(1.0, -0.2)), Some(0));
        assert_eq!(h.of(Vector2::zeros()), None);
    }
}
