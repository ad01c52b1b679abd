//! The HTML report of `ksi demo` (and of any map + query run): Markdown tables turned into
//! HTML, and three PNG figures referenced relatively: `trajectory.png` (top view), `recall.png`
//! (recall against the translation threshold) and `matches.png` (a query beside its map
//! reference with the PnP inlier correspondences). Files are written atomically.

use std::path::{Path, PathBuf};

use image::{Rgb, RgbImage};
use ksi_core::{Class, Pose};
use nalgebra::{Point2, Point3};

use crate::eval::recall_curve;
use crate::plot::{Canvas, line_px};
use crate::{MapperError, QueryResult, Result};

/// One localisation run drawn in the figures.
pub struct Run<'a> {
    /// Legend label.
    pub label: String,
    /// Its results.
    pub results: &'a [QueryResult],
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

fn save_png(img: &RgbImage, path: &Path) -> Result<()> {
    let mut bytes = Vec::new();
    image::DynamicImage::ImageRgb8(img.clone())
        .write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .map_err(|e| MapperError::Output { path: path.display().to_string(), message: e.to_string() })?;
    ksi_core::io::write_atomic(path, &bytes)?;
    Ok(())
}

/// Top view: map points (grey; trunk points cyan), map camera centres (blue), GT query
/// trajectory (black), each run's estimates (its colour) joined to their GT by a thin red line.
pub fn trajectory_png(input: &ReportInput<'_>) -> RgbImage {
    let mut xs: Vec<f64> = input.gt.iter().map(|p| p.translation.vector.x).collect();
    let mut ys: Vec<f64> = input.gt.iter().map(|p| p.translation.vector.y).collect();
    xs.extend(input.map_centres.iter().map(|c| c.x));
    ys.extend(input.map_centres.iter().map(|c| c.y));
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for (&x, &y) in xs.iter().zip(&ys) {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = 3.0;
    let mut c = Canvas::new(900, 900, x0 - pad, x1 + pad, y0 - pad, y1 + pad, true);
    c.axes(1.0, 1.0);
    for (p, class) in &input.map_points {
        let col = match class {
            Some(Class::Trunk) => Class::Trunk.colour(),
            Some(k) => k.colour(),
            None => [170, 170, 170],
        };
        c.dot((p.x, p.y), if class.is_some() { 1 } else { 0 }, col);
    }
    for m in &input.map_centres {
        c.dot((m.x, m.y), 3, [30, 90, 255]);
    }
    for w in input.gt.windows(2) {
        let (a, b) = (w[0].translation.vector, w[1].translation.vector);
        c.line((a.x, a.y), (b.x, b.y), [0, 0, 0], 2);
    }
    for run in &input.runs {
        for r in run.results {
            if let Some(p) = r.world_from_camera {
                let e = p.translation.vector;
                if let Some(g) = input.gt.get(r.frame) {
                    let g = g.translation.vector;
                    c.line((g.x, g.y), (e.x, e.y), [230, 40, 40], 1);
                }
                c.dot((e.x, e.y), 3, run.colour);
            }
        }
    }
    c.img
}

/// Recall (share of all queries) against the translation threshold, 0..5 m, one curve per run.
pub fn recall_png(runs: &[Run<'_>]) -> RgbImage {
    let mut c = Canvas::new(700, 450, 0.0, 5.0, 0.0, 1.0, false);
    c.axes(0.5, 0.1);
    for run in runs {
        let curve = recall_curve(run.results, 5.0, 200);
        for w in curve.windows(2) {
            c.line(w[0], w[1], run.colour, 2);
        }
    }
    c.img
}

/// Query (left) and map image (right) side by side with a line per inlier correspondence.
pub fn matches_png(ex: &MatchExample) -> RgbImage {
    let (w, h) = (ex.query.width() + ex.reference.width(), ex.query.height().max(ex.reference.height()));
    let mut img = RgbImage::from_pixel(w, h, Rgb([0, 0, 0]));
    image::imageops::overlay(&mut img, &ex.query, 0, 0);
    image::imageops::overlay(&mut img, &ex.reference, ex.query.width() as i64, 0);
    let off = ex.query.width() as f64;
    for (k, (a, b)) in ex.pairs.iter().enumerate() {
        // Cycle a few bright colours so neighbouring lines can be told apart.
        let col = [[0, 255, 0], [255, 255, 0], [0, 255, 255], [255, 128, 0]][k % 4];
        line_px(&mut img, (a.x, a.y), (b.x + off, b.y), col, 1);
    }
    img
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Markdown (pipe tables and plain lines) to HTML.
pub fn markdown_to_html(md: &str) -> String {
    let mut out = String::new();
    let mut in_table = false;
    let mut header = true;
    for line in md.lines() {
        let t = line.trim();
        if t.starts_with('|') {
            if t.chars().all(|c| matches!(c, '|' | '-' | ':' | ' ')) {
                continue;
            }
            if !in_table {
                out.push_str("<table>\n");
                in_table = true;
                header = true;
            }
            let cells: Vec<&str> = t.trim_matches('|').split('|').map(|c| c.trim()).collect();
            let tag = if header { "th" } else { "td" };
            out.push_str("<tr>");
            for c in cells {
                out.push_str(&format!("<{tag}>{}</{tag}>", esc(c).replace("**", "")));
            }
            out.push_str("</tr>\n");
            header = false;
        } else {
            if in_table {
                out.push_str("</table>\n");
                in_table = false;
            }
            if t.starts_with('#') {
                out.push_str(&format!("<h3>{}</h3>\n", esc(t.trim_start_matches('#').trim())));
            } else if !t.is_empty() {
                out.push_str(&format!("<p>{}</p>\n", esc(t)));
            }
        }
    }
    if in_table {
        out.push_str("</table>\n");
    }
    out
}

/// Writes `report.html` and its PNGs into `dir`; returns the files written.
pub fn write_report(dir: &Path, input: &ReportInput<'_>) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| MapperError::Output { path: dir.display().to_string(), message: e.to_string() })?;
    let mut files = Vec::new();
    let traj = dir.join("trajectory.png");
    save_png(&trajectory_png(input), &traj)?;
    files.push(traj);
    let rec = dir.join("recall.png");
    save_png(&recall_png(&input.runs), &rec)?;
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
        "<h2>Trajectory (top view)</h2>\n<p>x across the rows, y along them, grid 1 m. Black: GT query trajectory; blue: map camera centres; small dots: map points (cyan trunk, orange building, red pole, purple pipe, grey unlabelled); estimates: {legend}; thin red lines join each estimate to its GT position. Failed queries have no estimate.</p>\n<img src=\"trajectory.png\" alt=\"trajectory\">\n"
    ));
    html.push_str(&format!(
        "<h2>Recall vs translation threshold</h2>\n<p>Share of all queries (failures count as misses) localised within the threshold; x 0 to 5 m (grid 0.5 m), y 0 to 1 (grid 0.1). {legend}</p>\n<img src=\"recall.png\" alt=\"recall curve\">\n"
    ));
    if let Some(ex) = &input.example {
        let m = dir.join("matches.png");
        save_png(&matches_png(ex), &m)?;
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
        let h = markdown_to_html("intro\n\n| a | b |\n|---|---|\n| 1 | <2> |\n");
        assert!(h.contains("<p>intro</p>"));
        assert!(h.contains("<tr><th>a</th><th>b</th></tr>"));
        assert!(h.contains("<tr><td>1</td><td>&lt;2&gt;</td></tr>"));
        assert!(h.trim_end().ends_with("</table>"));
    }
}
