//! Months and how the vineyard looks in each: foliage stage, grass, sun and exposure.

use serde::{Deserialize, Serialize};

/// A month of the year (the sim models March to October; others fall back to the nearest stage).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[allow(missing_docs)]
pub enum Month {
    January,
    February,
    March,
    April,
    May,
    June,
    July,
    August,
    September,
    October,
    November,
    December,
}

impl Month {
    /// All months in calendar order.
    pub const ALL: [Month; 12] = [
        Month::January,
        Month::February,
        Month::March,
        Month::April,
        Month::May,
        Month::June,
        Month::July,
        Month::August,
        Month::September,
        Month::October,
        Month::November,
        Month::December,
    ];

    /// Lower-case English name.
    pub fn name(self) -> &'static str {
        ["january", "february", "march", "april", "may", "june", "july", "august", "september", "october", "november", "december"]
            [self as usize]
    }

    /// 1-based month number.
    pub fn number(self) -> u32 {
        self as u32 + 1
    }

    /// Parses a month name or its first three letters.
    pub fn parse(s: &str) -> Option<Month> {
        let s = s.trim().to_ascii_lowercase();
        Month::ALL.into_iter().find(|m| m.name() == s || (s.len() == 3 && m.name().starts_with(&s)))
    }

    /// Appearance parameters of this month.
    pub fn look(self) -> Look {
        use Month::*;
        match self {
            December | January | February | March => Look {
                leaves_per_vine: 0,
                leaf_size: 0.0,
                canopy_bottom: 0.0,
                canopy_top: 0.0,
                buds: false,
                grapes: false,
                grass_cover: 0.12,
                grass_dry: 0.6,
                sun_elevation_deg: 28.0,
                sun_azimuth_deg: 160.0,
                sun: [1.0, 0.92, 0.82],
                sky: [0.55, 0.62, 0.72],
                exposure: 1.05,
                leaf_tint: [0.0, 0.0, 0.0],
                clouds: 0.55,
            },
            April => Look {
                leaves_per_vine: 0,
                leaf_size: 0.0,
                canopy_bottom: 0.0,
                canopy_top: 0.0,
                buds: true,
                grapes: false,
                grass_cover: 0.35,
                grass_dry: 0.1,
                sun_elevation_deg: 40.0,
                sun_azimuth_deg: 170.0,
                sun: [1.0, 0.95, 0.88],
                sky: [0.5, 0.62, 0.8],
                exposure: 1.0,
                leaf_tint: [0.35, 0.55, 0.12],
                clouds: 0.45,
            },
            May => Look {
                leaves_per_vine: 70,
                leaf_size: 0.08,
                canopy_bottom: 0.02,
                canopy_top: 0.55,
                buds: false,
                grapes: false,
                grass_cover: 0.6,
                grass_dry: 0.0,
                sun_elevation_deg: 50.0,
                sun_azimuth_deg: 175.0,
                sun: [1.0, 0.97, 0.92],
                sky: [0.45, 0.6, 0.85],
                exposure: 0.95,
                leaf_tint: [0.3, 0.55, 0.1],
                clouds: 0.35,
            },
            June | July => Look {
                leaves_per_vine: 260,
                leaf_size: 0.12,
                canopy_bottom: -0.16,
                canopy_top: 1.05,
                buds: false,
                grapes: false,
                grass_cover: 0.75,
                grass_dry: 0.15,
                sun_elevation_deg: 58.0,
                sun_azimuth_deg: 180.0,
                sun: [1.0, 0.98, 0.94],
                sky: [0.42, 0.58, 0.88],
                exposure: 0.9,
                leaf_tint: [0.17, 0.42, 0.07],
                clouds: 0.2,
            },
            August | September | October | November => Look {
                leaves_per_vine: 380,
                leaf_size: 0.14,
                canopy_bottom: -0.25,
                canopy_top: 1.15,
                buds: false,
                grapes: true,
                grass_cover: 0.65,
                grass_dry: 0.75,
                sun_elevation_deg: 38.0,
                sun_azimuth_deg: 200.0,
                sun: [1.0, 0.9, 0.76],
                sky: [0.5, 0.62, 0.82],
                exposure: 1.0,
                leaf_tint: [0.2, 0.36, 0.08],
                clouds: 0.3,
            },
        }
    }

    /// Appearance of this month in world v2: smaller, darker and denser leaves whose canopy hangs
    /// to 0.4-0.5 m above the ground in June and September (v1 keeps [`Month::look`]).
    pub fn look_v2(self) -> Look {
        use Month::*;
        let mut l = self.look();
        match self {
            April => {
                l.leaf_tint = [0.2, 0.34, 0.07];
            }
            May => {
                l.leaves_per_vine = 240;
                l.leaf_size = 0.06;
                l.canopy_bottom = -0.05;
                l.canopy_top = 0.5;
                l.leaf_tint = [0.13, 0.28, 0.05];
            }
            June | July => {
                l.leaves_per_vine = 850;
                l.leaf_size = 0.075;
                l.canopy_bottom = -0.41;
                l.canopy_top = 1.0;
                l.leaf_tint = [0.075, 0.19, 0.035];
            }
            August | September | October | November => {
                l.leaves_per_vine = 1000;
                l.leaf_size = 0.08;
                l.canopy_bottom = -0.44;
                l.canopy_top = 1.05;
                l.leaf_tint = [0.085, 0.17, 0.035];
            }
            _ => {}
        }
        l
    }

    /// A representative date of the month in the recording year (used for stamps and session.json).
    pub fn date(self) -> (i32, u32, u32) {
        (2026, self.number(), 15)
    }
}

impl std::fmt::Display for Month {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How a month looks.
#[derive(Debug, Clone, PartialEq)]
pub struct Look {
    /// Leaves per vine (0 = bare).
    pub leaves_per_vine: usize,
    /// Leaf size, metres.
    pub leaf_size: f32,
    /// Canopy bottom relative to the cordon height, metres (negative hangs below it).
    pub canopy_bottom: f32,
    /// Canopy top relative to the cordon height, metres.
    pub canopy_top: f32,
    /// Green buds on the cordon arms.
    pub buds: bool,
    /// Grape clusters below the cordon.
    pub grapes: bool,
    /// Share of the alley covered by grass, 0..1.
    pub grass_cover: f32,
    /// How dry (yellow) the grass is, 0..1.
    pub grass_dry: f32,
    /// Sun elevation, degrees.
    pub sun_elevation_deg: f32,
    /// Sun azimuth, degrees clockwise from north (+y).
    pub sun_azimuth_deg: f32,
    /// Sun colour (linear RGB).
    pub sun: [f32; 3],
    /// Sky colour at the zenith (linear RGB).
    pub sky: [f32; 3],
    /// Exposure multiplier of the camera.
    pub exposure: f32,
    /// Base leaf colour (linear RGB).
    pub leaf_tint: [f32; 3],
    /// Cloud cover, 0..1.
    pub clouds: f32,
}

/// Days since 1970-01-01 of a civil date (proleptic Gregorian), for UNIX stamps.
pub fn days_from_civil(y: i32, m: u32, d: u32) -> i64 {
    let y = if m <= 2 { y - 1 } else { y } as i64;
    let era = if y >= 0 { y } else { y - 399 } / 400;
    let yoe = y - era * 400;
    let m = m as i64;
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + d as i64 - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146097 + doe - 719468
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_dates() {
        assert_eq!(Month::parse("Sep"), Some(Month::September));
        assert_eq!(Month::parse("march"), Some(Month::March));
        assert_eq!(Month::parse("smarch"), None);
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(days_from_civil(2000, 3, 1), 11017);
        assert!(Month::September.look().leaves_per_vine > Month::June.look().leaves_per_vine);
        assert_eq!(Month::March.look().leaves_per_vine, 0);
    }
}
