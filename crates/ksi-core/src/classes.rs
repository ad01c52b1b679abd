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

/// How foreign class names (a model's, a labelme file's labels) map to the suite's classes:
/// `name=suite` relabels, `name=-` drops the class; names not listed map to the suite class of
/// the same name. The `--class-map` syntax of `ksi segment`, `ksi-annotate` and
/// `ksi data import --format labelme`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ClassMap {
    entries: Vec<(String, Option<Class>)>,
}

impl ClassMap {
    /// Parses `cordon=trunk,post=pole,grass=-` (spaces allowed; an empty text is the empty map).
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut entries: Vec<(String, Option<Class>)> = Vec::new();
        for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (m, to) = part.split_once('=').ok_or_else(|| format!("`{part}`: expected model=suite or model=-"))?;
            let (m, to) = (m.trim(), to.trim());
            if m.is_empty() {
                return Err(format!("`{part}`: empty model class name"));
            }
            let c = if to == "-" {
                None
            } else {
                Some(Class::from_name(to).ok_or_else(|| {
                    format!(
                        "`{part}`: `{to}` is not a suite class (one of {}, or - to drop)",
                        Class::ALL.iter().map(|c| c.name()).collect::<Vec<_>>().join(", ")
                    )
                })?)
            };
            if entries.iter().any(|(n, _)| n == m) {
                return Err(format!("`{m}` is mapped twice"));
            }
            entries.push((m.to_string(), c));
        }
        Ok(Self { entries })
    }

    /// The mapping of model class `name`: `Some(Some(c))` relabelled, `Some(None)` dropped,
    /// `None` not listed.
    pub fn get(&self, name: &str) -> Option<Option<Class>> {
        self.entries.iter().find(|(n, _)| n == name).map(|(_, c)| *c)
    }

    /// Whether nothing is mapped.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The map in the `--class-map` syntax (stored with the predictions' provenance).
    pub fn to_text(&self) -> String {
        self.entries.iter().map(|(n, c)| format!("{n}={}", c.map_or("-", |c| c.name()))).collect::<Vec<_>>().join(",")
    }

    /// The mapped (foreign) names, in the order given.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.entries.iter().map(|(n, _)| n.as_str())
    }

    /// The suite class of a foreign `name`: the map's entry, else the suite class of that name
    /// (case-insensitive). `Some(None)`: dropped by the map; `None`: neither mapped nor a class.
    pub fn resolve(&self, name: &str) -> Option<Option<Class>> {
        self.get(name).or_else(|| Class::from_name(name).map(Some))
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

    #[test]
    fn class_map_resolves_mapped_dropped_suite_and_unknown_names() {
        let m = ClassMap::parse("cordon=trunk, grass=-").expect("map");
        assert_eq!(m.resolve("cordon"), Some(Some(Class::Trunk)));
        assert_eq!(m.resolve("grass"), Some(None));
        assert_eq!(m.resolve("Pole"), Some(Some(Class::Pole)));
        assert_eq!(m.resolve("wire"), None);
        assert_eq!(m.to_text(), "cordon=trunk,grass=-");
        assert_eq!(m.names().collect::<Vec<_>>(), ["cordon", "grass"]);
    }
}
