//! Who plans a run: the active-inference agent or the frontier explorer.

/// Who decides where to go next: the active-inference agent, or the frontier explorer
/// that serves as its yardstick (same simulator, perception step clock and control).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Planner {
    /// The active-inference agent (node `inference`).
    #[default]
    Aif,
    /// Yamauchi's frontier exploration on an occupancy grid (node `frontier`).
    Frontier,
}

impl Planner {
    /// Its name on the command line (`--planner`) and in reports.
    pub fn label(self) -> &'static str {
        match self {
            Planner::Aif => "aif",
            Planner::Frontier => "frontier",
        }
    }

    /// Whether this is the active-inference agent (the default).
    pub fn is_aif(&self) -> bool {
        *self == Planner::Aif
    }

    /// The node that plays the planner.
    pub fn node(self) -> &'static str {
        match self {
            Planner::Aif => "inference",
            Planner::Frontier => "frontier",
        }
    }

    /// The nodes of a run, in start order.
    pub(crate) fn nodes(self) -> [&'static str; 4] {
        ["sim", "perception", self.node(), "control"]
    }
}
