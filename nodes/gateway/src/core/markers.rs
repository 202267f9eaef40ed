//! A view of the cognitive map → `visualization_msgs/MarkerArray` for RViz
//! (`/aifnav/map_markers`, transient-local).
//!
//! - namespace `aifnav/states`: one sphere per state, coloured by its observation (a hue
//!   per observation id, grey without one); imagined states are translucent and smaller
//!   (RViz has no hollow sphere);
//! - `aifnav/edges`: one `LINE_LIST` segment per edge, its width growing with the
//!   transition probability;
//! - `aifnav/believed`: a larger translucent yellow sphere around the believed state.
//!
//! The array starts with a `DELETEALL` so states and edges that disappeared do not
//! linger.

use std::collections::HashMap;

use aifnav_messages::FieldName;
use serde::{Deserialize, Serialize};

use super::reject::{Rejection, check};
use crate::ros::msg::builtin_interfaces::Time;
use crate::ros::msg::geometry_msgs::{Point, Pose, Vector3};
use crate::ros::msg::std_msgs::{ColorRGBA, Header};
use crate::ros::msg::visualization_msgs::{Marker, MarkerArray};

/// Whether a state was visited or only imagined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum StateStatus {
    /// The robot has been there.
    Visited,
    /// Predicted, not yet visited.
    Imagined,
}

/// One state of the map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StateView {
    /// State id.
    pub id: u32,
    /// Position, metres (in the configured frame).
    pub x: f64,
    /// Position, metres.
    pub y: f64,
    /// Visited or imagined.
    pub status: StateStatus,
    /// The observation (view) id it is associated with, if any.
    pub observation: Option<u32>,
}

/// One transition of the map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EdgeView {
    /// From state id.
    pub from: u32,
    /// To state id.
    pub to: u32,
    /// Transition probability, `[0, 1]`.
    pub probability: f64,
}

/// The map as RViz should show it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MapView {
    /// The states.
    pub states: Vec<StateView>,
    /// The edges between them.
    pub edges: Vec<EdgeView>,
    /// The believed state, if any.
    pub believed: Option<u32>,
}

/// How the map is drawn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MarkerConfig {
    /// Frame of the markers.
    pub frame_id: String,
    /// Diameter of a visited state's sphere, metres.
    pub state_diameter: f64,
    /// Line width of an edge of probability 0, metres.
    pub edge_width_min: f64,
    /// Line width of an edge of probability 1, metres.
    pub edge_width_max: f64,
}

impl Default for MarkerConfig {
    fn default() -> Self {
        Self {
            frame_id: "odom".into(),
            state_diameter: 0.25,
            edge_width_min: 0.01,
            edge_width_max: 0.08,
        }
    }
}

/// Namespace of the state spheres.
pub const NS_STATES: &str = "aifnav/states";
/// Namespace of the edges.
pub const NS_EDGES: &str = "aifnav/edges";
/// Namespace of the believed-state highlight.
pub const NS_BELIEVED: &str = "aifnav/believed";

/// The colour of observation `id`: hues spread by the golden angle, full saturation.
pub fn observation_colour(id: Option<u32>) -> ColorRGBA {
    let Some(id) = id else {
        return ColorRGBA {
            r: 0.6,
            g: 0.6,
            b: 0.6,
            a: 1.0,
        };
    };
    let h = (f64::from(id) * 0.618_033_988_75).fract() * 6.0;
    let x = (1.0 - (h % 2.0 - 1.0).abs()) as f32;
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    ColorRGBA { r, g, b, a: 1.0 }
}

/// Draws `view`, stamped `now_ns`. Rejects non-finite positions, probabilities outside
/// `[0, 1]`, duplicate state ids and edges or a believed state naming an unknown state.
pub fn map_markers(
    view: &MapView,
    cfg: &MarkerConfig,
    now_ns: u64,
) -> Result<MarkerArray, Rejection> {
    let header = Header {
        stamp: Time::from_nanos(now_ns),
        frame_id: cfg.frame_id.clone(),
    };
    let at = state_positions(view)?;
    let lookup = |field: FieldName, id: u32| {
        at.get(&id).copied().ok_or(Rejection::Inconsistent {
            field,
            value: id.into(),
            reason: "no state has this id".into(),
        })
    };

    let base = Marker {
        header: header.clone(),
        action: Marker::ADD,
        ..Marker::default()
    };
    let mut markers = Vec::with_capacity(2 + view.states.len() + view.edges.len());
    markers.push(Marker {
        header: header.clone(),
        action: Marker::DELETEALL,
        ..Marker::default()
    });
    for s in &view.states {
        markers.push(state_marker(s, at[&s.id], cfg, &base));
    }
    for (i, e) in view.edges.iter().enumerate() {
        let p = check::finite(FieldName::at("MapView.edges.probability", i), e.probability)?;
        if !(0.0..=1.0).contains(&p) {
            return Err(Rejection::OutOfRange {
                field: FieldName::at("MapView.edges.probability", i),
                value: p,
                expected: "within [0, 1]",
            });
        }
        let a = lookup(FieldName::at("MapView.edges.from", i), e.from)?;
        let b = lookup(FieldName::at("MapView.edges.to", i), e.to)?;
        let width = cfg.edge_width_min + p * (cfg.edge_width_max - cfg.edge_width_min);
        markers.push(Marker {
            ns: NS_EDGES.into(),
            id: i as i32,
            r#type: Marker::LINE_LIST,
            scale: Vector3 {
                x: width,
                ..Vector3::default()
            },
            color: ColorRGBA {
                r: 0.2,
                g: 0.2,
                b: 0.9,
                a: (0.3 + 0.7 * p) as f32,
            },
            points: vec![a, b],
            ..base.clone()
        });
    }
    if let Some(id) = view.believed {
        let position = lookup(FieldName::new("MapView.believed"), id)?;
        markers.push(believed_marker(position, cfg, base));
    }
    Ok(MarkerArray { markers })
}

/// Every state's position by id (finite, and no id twice).
fn state_positions(view: &MapView) -> Result<HashMap<u32, Point>, Rejection> {
    let mut at: HashMap<u32, Point> = HashMap::with_capacity(view.states.len());
    for (i, s) in view.states.iter().enumerate() {
        check::finite(FieldName::at("MapView.states.x", i), s.x)?;
        check::finite(FieldName::at("MapView.states.y", i), s.y)?;
        if at
            .insert(
                s.id,
                Point {
                    x: s.x,
                    y: s.y,
                    z: 0.0,
                },
            )
            .is_some()
        {
            return Err(Rejection::Inconsistent {
                field: FieldName::at("MapView.states.id", i),
                value: s.id.into(),
                reason: "a state with this id came earlier".into(),
            });
        }
    }
    Ok(at)
}

/// The sphere of state `s` at `position`: smaller and faint when imagined, coloured by
/// its observation.
fn state_marker(s: &StateView, position: Point, cfg: &MarkerConfig, base: &Marker) -> Marker {
    let imagined = s.status == StateStatus::Imagined;
    let d = if imagined {
        0.7 * cfg.state_diameter
    } else {
        cfg.state_diameter
    };
    let mut color = observation_colour(s.observation);
    color.a = if imagined { 0.3 } else { 1.0 };
    Marker {
        ns: NS_STATES.into(),
        id: s.id as i32,
        r#type: Marker::SPHERE,
        pose: Pose {
            position,
            ..Pose::default()
        },
        scale: Vector3 { x: d, y: d, z: d },
        color,
        ..base.clone()
    }
}

/// The larger, translucent sphere on the believed state (at `position`).
fn believed_marker(position: Point, cfg: &MarkerConfig, base: Marker) -> Marker {
    let d = 1.8 * cfg.state_diameter;
    Marker {
        ns: NS_BELIEVED.into(),
        id: 0,
        r#type: Marker::SPHERE,
        pose: Pose {
            position,
            ..Pose::default()
        },
        scale: Vector3 { x: d, y: d, z: d },
        color: ColorRGBA {
            r: 1.0,
            g: 0.85,
            b: 0.0,
            a: 0.5,
        },
        ..base
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::RejectKind;

    pub(crate) fn view() -> MapView {
        MapView {
            states: vec![
                StateView {
                    id: 0,
                    x: 0.0,
                    y: 0.0,
                    status: StateStatus::Visited,
                    observation: Some(0),
                },
                StateView {
                    id: 1,
                    x: 1.0,
                    y: 0.0,
                    status: StateStatus::Visited,
                    observation: Some(1),
                },
                StateView {
                    id: 7,
                    x: 1.0,
                    y: 1.0,
                    status: StateStatus::Imagined,
                    observation: None,
                },
            ],
            edges: vec![
                EdgeView {
                    from: 0,
                    to: 1,
                    probability: 0.9,
                },
                EdgeView {
                    from: 1,
                    to: 7,
                    probability: 0.1,
                },
            ],
            believed: Some(1),
        }
    }

    #[test]
    fn draws_states_edges_and_belief() {
        let cfg = MarkerConfig::default();
        let m = map_markers(&view(), &cfg, 1_000_000_000).unwrap().markers;
        assert_eq!(m.len(), 1 + 3 + 2 + 1);
        assert_eq!(m[0].action, Marker::DELETEALL);
        let states: Vec<&Marker> = m.iter().filter(|k| k.ns == NS_STATES).collect();
        assert!(states.iter().all(|k| k.r#type == Marker::SPHERE));
        assert_eq!(states[2].id, 7);
        assert!(states[2].color.a < 1.0 && states[2].scale.x < states[0].scale.x);
        assert_ne!(states[0].color, states[1].color);
        let edges: Vec<&Marker> = m.iter().filter(|k| k.ns == NS_EDGES).collect();
        assert!(
            edges
                .iter()
                .all(|k| k.r#type == Marker::LINE_LIST && k.points.len() == 2)
        );
        assert!(edges[0].scale.x > edges[1].scale.x);
        assert!((edges[0].scale.x - (0.01 + 0.9 * 0.07)).abs() < 1e-12);
        assert_eq!(
            edges[1].points[1],
            Point {
                x: 1.0,
                y: 1.0,
                z: 0.0
            }
        );
        let believed = m.iter().find(|k| k.ns == NS_BELIEVED).unwrap();
        assert_eq!(
            believed.pose.position,
            Point {
                x: 1.0,
                y: 0.0,
                z: 0.0
            }
        );
        assert!(believed.scale.x > states[1].scale.x);
        assert!(
            m.iter()
                .all(|k| k.header.frame_id == "odom" && k.header.stamp.sec == 1)
        );
    }

    #[test]
    fn rejects_bad_views() {
        let cfg = MarkerConfig::default();
        let mut v = view();
        v.edges[1].to = 42;
        let e = map_markers(&v, &cfg, 0).unwrap_err();
        assert_eq!(e.field(), FieldName::at("MapView.edges.to", 1));
        let mut v = view();
        v.edges[0].probability = 1.5;
        assert_eq!(
            map_markers(&v, &cfg, 0).unwrap_err().kind(),
            RejectKind::OutOfRange
        );
        let mut v = view();
        v.states[1].y = f64::NAN;
        assert_eq!(
            map_markers(&v, &cfg, 0).unwrap_err().kind(),
            RejectKind::NotFinite
        );
        let mut v = view();
        v.states[2].id = 0;
        assert_eq!(
            map_markers(&v, &cfg, 0).unwrap_err().kind(),
            RejectKind::Inconsistent
        );
        let mut v = view();
        v.believed = Some(3);
        assert!(map_markers(&v, &cfg, 0).is_err());
    }

    #[test]
    fn colours_are_valid_and_distinct() {
        let cs: Vec<ColorRGBA> = (0..20).map(|i| observation_colour(Some(i))).collect();
        for c in &cs {
            for v in [c.r, c.g, c.b] {
                assert!((0.0..=1.0).contains(&v), "{c:?}");
            }
        }
        for i in 0..cs.len() {
            for j in i + 1..cs.len() {
                assert_ne!(cs[i], cs[j], "{i} {j}");
            }
        }
    }
}
