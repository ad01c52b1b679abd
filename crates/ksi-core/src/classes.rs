//! The six SemanticBLT classes and their colours, used by every tool.

use serde::{Deserialize, Serialize};

/// An object class of the SemanticBLT label set. The 0-based index is the alphabetical order
/// (the YOLO class id); COCO category ids are `index + 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Class {
    /// Sheds and other buildings.
    Building,
    /// Irrigation pipes.
    Pipe,
    /// Trellis posts.
    Pole,
    /// Other robots.
    Robot,
    /// Vine trunks (with their cordon arms).
    Trunk,
    /// Tractors and other vehicles.
    Vehicle,
}

impl Class {
    /// All classes in index order.
    pub const ALL: [Class; 6] = [Class::Building, Class::Pipe, Class::Pole, Class::Robot, Class::Trunk, Class::Vehicle];

    /// Lower-case name as written in files.
    pub fn name(self) -> &'static str {
        match self {
            Class::Building => "building",
            Class::Pipe => "pipe",
            Class::Pole => "pole",
            Class::Robot => "robot",
            Class::Trunk => "trunk",
            Class::Vehicle => "vehicle",
        }
    }

    /// 0-based index (YOLO class id).
    pub fn index(self) -> usize {
        self as usize
    }

    /// Class from its 0-based index.
    pub fn from_index(i: usize) -> Option<Class> {
        Class::ALL.get(i).copied()
    }

    /// Class from its name (case-insensitive).
    pub fn from_name(name: &str) -> Option<Class> {
        Class::ALL.into_iter().find(|c| c.name().eq_ignore_ascii_case(name.trim()))
    }

    /// Display colour (sRGB): building orange, pipe purple, pole red, robot blue, trunk cyan,
    /// vehicle yellow.
    pub fn colour(self) -> [u8; 3] {
        match self {
            Class::Building => [255, 140, 0],
            Class::Pipe => [148, 0, 211],
            Class::Pole => [230, 25, 25],
            Class::Robot => [30, 90, 255],
            Class::Trunk => [0, 230, 230],
            Class::Vehicle => [255, 225, 0],
        }
    }

    /// Whether KSI enriches keypoints on this class by default (the paper: trunks and buildings).
    pub fn semantic_by_default(self) -> bool {
        matches!(self, Class::Trunk | Class::Building)
    }
}

impl std::fmt::Display for Class {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Class {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Class::from_name(s).ok_or_else(|| {
            let names: Vec<_> = Class::ALL.iter().map(|c| c.name()).collect();
            format!("unknown class `{s}` (expected one of {})", names.join(", "))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_indices_round_trip() {
        for (i, c) in Class::ALL.iter().enumerate() {
            assert_eq!(c.index(), i);
            assert_eq!(Class::from_index(i), Some(*c));
            assert_eq!(c.name().parse::<Class>(), Ok(*c));
        }
        assert!("tree".parse::<Class>().unwrap_err().contains("unknown class `tree`"));
        assert_eq!(serde_json::to_string(&Class::Trunk).expect("json"), "\"trunk\"");
    }
}
