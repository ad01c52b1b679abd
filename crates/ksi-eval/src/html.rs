//! The HTML report of `ksi demo` (and of any map + query run).
//!
//! Takes Markdown sections, the map's points and cameras, the GT query trajectory and the
//! localisation runs with their scores; gives `report.html` (Markdown through pulldown-cmark)
//! and three PNG figures (plotters) referenced relatively: `trajectory.png` (top view),
//! `recall.png` (recall against the translation threshold) and `matches.png` (a query beside
//! its map reference with the PnP inlier correspondences). Files are written atomically.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use image::RgbImage;
use ksi_core::{Class, Pose};
use ksi_mapper::QueryResult;
use nalgebra::{Point2, Point3};

use crate::loc::QueryScore;
use crate::plot::{matches_png, recall_png, save_png, trajectory_png};

/// One localisation run drawn in the figures.
pub struct Run<'a> {
    /// Legend label.
    pub label: String,
    /// Its results.
    pub results: &'a [QueryResult],
    /// Their scores against GT, in the same order.
    pub scores: &'a [QueryScore],
    /// Colour.
    pub colour: [u8; 3],
}

/// The example match figure's inputs.
pub struct MatchExample {
    /// The query image.
    pub query: RgbImage,
    /// The map image.
    pub reference: RgbImage,
    /// Inlier correspondences (query pixel, map pixel).
    pub pairs: Vec<(Point2<f64>, Point2<f64>)>,
    /// Caption.
    pub caption: String,
}

/// What the report shows.
pub struct ReportInput<'a> {
    /// Page title.
    pub title: String,
    /// Sections: heading and Markdown (tables are converted; other lines become paragraphs).
    pub sections: Vec<(String, String)>,
    /// Map points and their class.
    pub map_points: Vec<(Point3<f64>, Option<Class>)>,
    /// Map camera centres.
    pub map_centres: Vec<Point3<f64>>,
    /// GT poses of the queries.
    pub gt: Vec<Pose>,
    /// Runs.
    pub runs: Vec<Run<'a>>,
    /// Example match.
    pub example: Option<MatchExample>,
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Markdown (CommonMark with pipe tables) to HTML, through pulldown-cmark.
pub fn markdown_to_html(md: &str) -> String {
    let parser = pulldown_cmark::Parser::new_ext(md, pulldown_cmark::Options::ENABLE_TABLES);
    let mut out = String::new();
    pulldown_cmark::html::push_html(&mut out, parser);
    out
}

/// Writes `report.html` and its PNGs into `dir`; returns the files written.
pub fn write_report(dir: &Path, input: &ReportInput<'_>) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut files = Vec::new();
    let traj = dir.join("trajectory.png");
    save_png(&trajectory_png(input)?, &traj)?;
    files.push(traj);
    let rec = dir.join("recall.png");
    save_png(&recall_png(&input.runs)?, &rec)?;
    files.push(rec);
    let legend: String = input
        .runs
        .iter()
        .map(|r| {
            format!("<span style=\"color:#{:02x}{:02x}{:02x}\">&#9679;</span> {} ", r.colour[0], r.colour[1], r.colour[2], esc(&r.label))
        })
        .collect();
    let mut html = format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>body{{font-family:sans-serif;max-width:1100px;margin:auto}}table{{border-collapse:collapse;margin:8px 0}}td,th{{border:1px solid #bbb;padding:3px 8px;font-size:13px}}th{{background:#eee}}img{{max-width:100%;border:1px solid #ccc}}</style></head><body>\n<h1>{t}</h1>\n",
        t = esc(&input.title)
    );
    for (h, md) in &input.sections {
        html.push_str(&format!("<h2>{}</h2>\n{}", esc(h), markdown_to_html(md)));
    }
    html.push_str(&format!(
        "<h2>Trajectory (top view)</h2>\n<p>x across the rows, y along them, metres. Black: GT query trajectory; blue: map camera centres; small dots: map points (cyan trunk, orange building, red pole, purple pipe, grey unlabelled); estimates: {legend}; thin red lines join each estimate to its GT position. Failed queries have no estimate.</p>\n<img src=\"trajectory.png\" alt=\"trajectory\">\n"
    ));
    html.push_str(&format!(
        "<h2>Recall vs translation threshold</h2>\n<p>Share of all queries (failures count as misses) localised within the threshold; x: threshold 0 to 5 m; y: recall 0 to 1. {legend}</p>\n<img src=\"recall.png\" alt=\"recall curve\">\n"
    ));
    if let Some(ex) = &input.example {
        let m = dir.join("matches.png");
        save_png(&matches_png(ex)?, &m)?;
        files.push(m);
        html.push_str(&format!("<h2>Example match</h2>\n<p>{}</p>\n<img src=\"matches.png\" alt=\"matches\">\n", esc(&ex.caption)));
    }
    html.push_str("</body></html>\n");
    let p = dir.join("report.html");
    ksi_core::io::write_atomic(&p, html.as_bytes())?;
    files.push(p);
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_tables_become_html_tables() {
        let h = markdown_to_html("intro\n\n| a | b |\n|---|---|\n| 1 | <2> |\n\n## Head\n");
        assert!(h.contains("<p>intro</p>"), "{h}");
        assert!(h.contains("<th>a</th>") && h.contains("<th>b</th>"), "{h}");
        assert!(h.contains("<td>1</td>"), "{h}");
        assert!(h.contains("<h2>Head</h2>"), "{h}");
        assert!(h.matches("<table>").count() == 1 && h.contains("</table>"), "{h}");
    }
}
