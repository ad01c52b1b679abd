//! `gnss.csv`: a session's GNSS fixes in its world (map) frame.
//!
//! One header line `timestamp,x,y,z,sigma_m`, then one fix per line: the stamp (s, the frames'
//! clock), the antenna position converted to the session's world frame (ENU metres; a NavSatFix
//! is converted with the datum the map uses) and the fix's horizontal standard deviation
//! (metres). Frames without a fix (dropouts) simply have no line near their stamp. Written by
//! `ksi sim` (GT plus the noise of a consumer GNSS receiver) so that synthetic and real
//! sessions give the localiser its prior the same way.

use std::path::Path;

use crate::error::{CoreError, Result};

/// The header line of `gnss.csv`.
pub const GNSS_HEADER: &str = "timestamp,x,y,z,sigma_m";

/// One GNSS fix in the session's world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssFix {
    /// Stamp, seconds.
    pub timestamp: f64,
    /// Position, world metres.
    pub xyz: [f64; 3],
    /// Horizontal standard deviation, metres.
    pub sigma_m: f64,
}

/// Reads `gnss.csv` (errors name the file and line).
pub fn read_gnss(path: &Path) -> Result<Vec<GnssFix>> {
    let text = std::fs::read_to_string(path).map_err(|e| CoreError::io(path, e))?;
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == GNSS_HEADER => {}
        other => {
            return Err(CoreError::invalid(
                path,
                format!("line 1: expected the header `{GNSS_HEADER}`, found `{}`", other.map_or("", |l| l.1)),
            ));
        }
    }
    let mut out: Vec<GnssFix> = Vec::new();
    for (k, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let bad = |m: String| CoreError::invalid(path, format!("line {}: {m}", k + 1));
        let v: Vec<f64> =
            line.split(',').map(|f| f.trim().parse::<f64>().map_err(|_| bad(format!("`{f}` is not a number")))).collect::<Result<_>>()?;
        if v.len() != 5 {
            return Err(bad(format!("{} fields, expected 5 ({GNSS_HEADER})", v.len())));
        }
        if v.iter().any(|x| !x.is_finite()) || v[4] <= 0.0 {
            return Err(bad("values must be finite and sigma_m > 0".into()));
        }
        if out.last().is_some_and(|p| p.timestamp >= v[0]) {
            return Err(bad(format!("stamp {} is not after the previous one", v[0])));
        }
        out.push(GnssFix { timestamp: v[0], xyz: [v[1], v[2], v[3]], sigma_m: v[4] });
    }
    Ok(out)
}

/// Writes `gnss.csv` atomically.
pub fn write_gnss(path: &Path, fixes: &[GnssFix]) -> Result<()> {
    let mut s = format!("{GNSS_HEADER}\n");
    for f in fixes {
        s.push_str(&format!("{:.6},{:.4},{:.4},{:.4},{:.3}\n", f.timestamp, f.xyz[0], f.xyz[1], f.xyz[2], f.sigma_m));
    }
    crate::io::write_atomic(path, s.as_bytes())
}

/// The fix nearest to `stamp` within `tolerance` seconds.
pub fn fix_at(fixes: &[GnssFix], stamp: f64, tolerance: f64) -> Option<&GnssFix> {
    let i = fixes.partition_point(|f| f.timestamp < stamp);
    [i.checked_sub(1), Some(i)]
        .into_iter()
        .flatten()
        .filter_map(|j| fixes.get(j))
        .filter(|f| (f.timestamp - stamp).abs() <= tolerance)
        .min_by(|a, b| (a.timestamp - stamp).abs().total_cmp(&(b.timestamp - stamp).abs()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_lookup_and_errors_name_the_line() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("gnss.csv");
        let fixes = vec![
            GnssFix { timestamp: 1.0, xyz: [1.0, 2.0, 0.5], sigma_m: 1.0 },
            GnssFix { timestamp: 3.0, xyz: [4.0, 2.0, 0.5], sigma_m: 1.5 },
        ];
        write_gnss(&p, &fixes).expect("write");
        assert_eq!(read_gnss(&p).expect("read"), fixes);
        assert_eq!(fix_at(&fixes, 2.9, 0.2).map(|f| f.timestamp), Some(3.0));
        assert_eq!(fix_at(&fixes, 1.1, 0.2).map(|f| f.timestamp), Some(1.0));
        assert!(fix_at(&fixes, 2.0, 0.2).is_none(), "a dropout has no fix");
        std::fs::write(&p, "timestamp,x,y,z,sigma_m\n1,2,3,4,1\n2,x,3,4,1\n").expect("write");
        let e = read_gnss(&p).expect_err("bad").to_string();
        assert!(e.contains("line 3") && e.contains("`x`") && e.contains("gnss.csv"), "{e}");
        std::fs::write(&p, "t,x\n").expect("write");
        assert!(read_gnss(&p).expect_err("header").to_string().contains("header"));
        std::fs::write(&p, "timestamp,x,y,z,sigma_m\n2,0,0,0,1\n1,0,0,0,1\n").expect("write");
        assert!(read_gnss(&p).expect_err("order").to_string().contains("not after"));
    }
}
