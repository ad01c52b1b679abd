//! The PNG figures of the evaluation, drawn with plotters (bitmap backend, text with the
//! Ubuntu font that egui ships in `epaint_default_fonts`, so no system font is needed):
//! instance accuracy against the baseline, the localisation report's top view, recall curve
//! and example match, and the dataset's instances per class and month (`ksi data stats --png`). Takes reports and runs; gives `image::RgbImage`s ([`save_png`] writes one
//! atomically).

use std::path::Path;
use std::sync::OnceLock;

use anyhow::{Context, Result, anyhow};
use image::RgbImage;
use ksi_core::Class;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::html::{MatchExample, ReportInput, Run};
use crate::loc::recall_curve;
use crate::report::BaselineReport;

/// The caption of [`baseline_curve_png`] (printed with the tables).
pub const BASELINE_CURVE_CAPTION: &str = "instance accuracy against the distance between the two cameras, one panel per \
     configuration and one colour per month; solid lines with dots: (a), semantic-semantic matches on the same instance; thin \
     lines with crosses: (a'), over every match whose first keypoint is on an instance.";

const FONT: &str = "sans-serif";

/// Registers the font once; plotters' text needs it.
fn font() -> Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, epaint_default_fonts::UBUNTU_LIGHT).is_ok());
    if ok { Ok(()) } else { Err(anyhow!("plot: the embedded font could not be loaded")) }
}

fn plot_err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("plot: {e}")
}

/// Draws with `f` on a white `w` x `h` canvas and returns the pixels.
fn render(w: u32, h: u32, f: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()>) -> Result<RgbImage> {
    font()?;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        f(&root)?;
        root.present().map_err(plot_err)?;
    }
    RgbImage::from_raw(w, h, buf).context("plot: buffer size")
}

/// Writes `img` as PNG to `path` atomically.
pub fn save_png(img: &RgbImage, path: &Path) -> Result<()> {
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png).with_context(|| format!("encoding {}", path.display()))?;
    ksi_core::io::write_atomic(path, &bytes).with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// The figures' legend box (series labels) at `pos`.
fn legend<'a, DB, CT>(chart: &mut ChartContext<'a, DB, CT>, pos: SeriesLabelPosition) -> Result<()>
where
    DB: DrawingBackend + 'a,
    CT: CoordTranslate,
{
    chart
        .configure_series_labels()
        .position(pos)
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(plot_err)
}

/// Colour of the k-th month (or run) of a figure.
fn palette(k: usize) -> RGBColor {
    const C: [(u8, u8, u8); 8] =
        [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75), (227, 119, 194), (127, 127, 127)];
    let c = C[k % C.len()];
    RGBColor(c.0, c.1, c.2)
}

/// The caption of [`stats_png`].
pub const STATS_CAPTION: &str = "instances per class (bars in the class colours) and month (groups) of the given sessions";

/// Instances per class and month of a dataset ([`ksi_dataset::Stats`]): one group of six bars
/// (the suite's classes, in their colours, legend at the top right) per month, `560 + 90 x months`
/// by 380 pixels.
pub fn stats_png(st: &ksi_dataset::Stats) -> Result<RgbImage> {
    let months: Vec<String> = {
        let set: std::collections::BTreeSet<String> = st.images.keys().cloned().chain(st.cells.keys().map(|(_, m)| m.clone())).collect();
        set.into_iter().collect()
    };
    let n = months.len().max(1);
    let count = |c: Class, m: &str| st.cells.get(&(c, m.to_string())).map_or(0, |s| s.instances);
    let ymax = months.iter().flat_map(|m| Class::ALL.map(|c| count(c, m))).max().unwrap_or(0).max(1) as f64 * 1.4;
    let (w, h) = (560 + 90 * n as u32, 380u32);
    let bar = 0.8 / Class::ALL.len() as f64;
    render(w, h, |root| {
        root.fill(&WHITE).map_err(plot_err)?;
        let mut chart = ChartBuilder::on(root)
            .caption("Instances per class and month", (FONT, 18))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..n as f64, 0.0..ymax)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n * 2 + 1)
            .x_label_formatter(&|x| {
                let k = x.floor() as usize;
                if (x - k as f64 - 0.5).abs() < 1e-6 { months.get(k).cloned().unwrap_or_default() } else { String::new() }
            })
            .y_label_formatter(&|v| format!("{v:.0}"))
            .x_desc("month")
            .y_desc("instances")
            .label_style((FONT, 13))
            .draw()
            .map_err(plot_err)?;
        for (ci, c) in Class::ALL.into_iter().enumerate() {
            let [r, g, b] = c.colour();
            let col = RGBColor(r, g, b);
            let x0 = |m: usize| m as f64 + 0.1 + ci as f64 * bar;
            chart
                .draw_series(
                    months
                        .iter()
                        .enumerate()
                        .map(|(m, name)| Rectangle::new([(x0(m), 0.0), (x0(m) + bar * 0.9, count(c, name) as f64)], col.filled())),
                )
                .map_err(plot_err)?
                .label(c.name())
                .legend(move |(a, b)| Rectangle::new([(a, b - 5), (a + 10, b + 5)], col.filled()));
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

/// Writes [`stats_png`] of `st` to `path` (atomically); returns its size.
pub fn write_stats_png(st: &ksi_dataset::Stats, path: &Path) -> Result<(u32, u32)> {
    let img = stats_png(st)?;
    save_png(&img, path)?;
    Ok(img.dimensions())
}

/// Instance accuracy (a) and (a') against the baseline: one panel per configuration, one
/// colour per month (see [`BASELINE_CURVE_CAPTION`]).
pub fn baseline_curve_png(report: &BaselineReport) -> Result<RgbImage> {
    let Some(first) = report.reports.first() else {
        return Err(anyhow!("plot: no baselines to draw"));
    };
    let panels = first.configs.len().max(1);
    let cols = if panels == 1 { 1 } else { 2 };
    let rows = panels.div_ceil(cols);
    let bmax = report.rule.baselines_m.iter().copied().fold(0.0f64, f64::max);
    render(560 * cols as u32, 380 * rows as u32, |root| {
        root.fill(&WHITE).map_err(plot_err)?;
        for (c, area) in root.split_evenly((rows, cols)).iter().enumerate().take(panels) {
            let mut chart = ChartBuilder::on(area)
                .caption(&first.configs[c].name, (FONT, 16))
                .margin(10)
                .x_label_area_size(36)
                .y_label_area_size(48)
                .build_cartesian_2d(0.0..bmax * 1.08, 0.0..100.0)
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .x_desc("baseline (m)")
                .y_desc("instance accuracy (%)")
                .label_style((FONT, 13))
                .draw()
                .map_err(plot_err)?;
            for (m, month) in first.months.iter().enumerate() {
                let col = palette(m);
                let series = |first_denominator: bool| -> Vec<(f64, f64)> {
                    report
                        .reports
                        .iter()
                        .zip(&report.rule.baselines_m)
                        .filter_map(|(r, &b)| {
                            let k = r.counts(c, m);
                            let v = if first_denominator { k.instance_accuracy_first() } else { k.instance_accuracy() };
                            v.map(|v| (b, 100.0 * v))
                        })
                        .collect()
                };
                let (a, a1) = (series(false), series(true));
                chart
                    .draw_series(LineSeries::new(a.clone(), col.stroke_width(2)))
                    .map_err(plot_err)?
                    .label(month.label.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2)));
                chart.draw_series(a.iter().map(|&p| Circle::new(p, 4, col.filled()))).map_err(plot_err)?;
                chart.draw_series(LineSeries::new(a1.clone(), col.stroke_width(1))).map_err(plot_err)?;
                chart.draw_series(a1.iter().map(|&p| Cross::new(p, 4, col.stroke_width(1)))).map_err(plot_err)?;
            }
            legend(&mut chart, SeriesLabelPosition::UpperRight)?;
        }
        Ok(())
    })
}

/// Data bounds grown so that one metre has the same length on both axes of a `w` x `h` area.
fn equal_bounds(mut x: (f64, f64), mut y: (f64, f64), w: f64, h: f64) -> ((f64, f64), (f64, f64)) {
    if !(x.0.is_finite() && x.1.is_finite() && y.0.is_finite() && y.1.is_finite()) {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    if x.1 - x.0 < 1e-9 {
        x.1 = x.0 + 1.0;
    }
    if y.1 - y.0 < 1e-9 {
        y.1 = y.0 + 1.0;
    }
    let s = ((x.1 - x.0) / w).max((y.1 - y.0) / h);
    let (cx, cy) = ((x.0 + x.1) / 2.0, (y.0 + y.1) / 2.0);
    ((cx - s * w / 2.0, cx + s * w / 2.0), (cy - s * h / 2.0, cy + s * h / 2.0))
}

/// Top view: map points (grey; labelled ones in their class colour), map camera centres
/// (blue), GT query trajectory (black), each run's estimates (its colour) joined to their GT by
/// a thin red line; axes in metres and a legend.
pub fn trajectory_png(input: &ReportInput<'_>) -> Result<RgbImage> {
    let (mut x, mut y) = ((f64::INFINITY, f64::NEG_INFINITY), (f64::INFINITY, f64::NEG_INFINITY));
    let centres =
        input.gt.iter().map(|p| (p.translation.vector.x, p.translation.vector.y)).chain(input.map_centres.iter().map(|c| (c.x, c.y)));
    for (px, py) in centres {
        x = (x.0.min(px), x.1.max(px));
        y = (y.0.min(py), y.1.max(py));
    }
    let pad = 3.0;
    let (w, h) = (900u32, 900u32);
    // Plot area: the canvas less the margins and label areas below.
    let (x, y) = equal_bounds((x.0 - pad, x.1 + pad), (y.0 - pad, y.1 + pad), (w - 20 - 50) as f64, (h - 20 - 40 - 30) as f64);
    render(w, h, |root| {
        root.fill(&WHITE).map_err(plot_err)?;
        let mut chart = ChartBuilder::on(root)
            .caption("Top view (metres)", (FONT, 18))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(x.0..x.1, y.0..y.1)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("x (m), across the rows")
            .y_desc("y (m), along the rows")
            .label_style((FONT, 13))
            .draw()
            .map_err(plot_err)?;
        let grey = RGBColor(170, 170, 170);
        chart
            .draw_series(input.map_points.iter().filter(|(_, c)| c.is_none()).map(|(p, _)| Pixel::new((p.x, p.y), grey)))
            .map_err(plot_err)?;
        let colour = |k: &Class| {
            let c = k.colour();
            RGBColor(c[0], c[1], c[2])
        };
        let trunk = colour(&Class::Trunk);
        chart
            .draw_series(input.map_points.iter().filter_map(|(p, c)| c.as_ref().map(|c| Circle::new((p.x, p.y), 1, colour(c).filled()))))
            .map_err(plot_err)?
            .label("map points (grey unlabelled, labelled in their class colour)")
            .legend(move |(a, b)| Circle::new((a + 9, b), 3, trunk.filled()));
        let blue = RGBColor(30, 90, 255);
        chart
            .draw_series(input.map_centres.iter().map(|m| Circle::new((m.x, m.y), 3, blue.filled())))
            .map_err(plot_err)?
            .label("map cameras")
            .legend(move |(a, b)| Circle::new((a + 9, b), 3, blue.filled()));
        chart
            .draw_series(LineSeries::new(input.gt.iter().map(|p| (p.translation.vector.x, p.translation.vector.y)), BLACK.stroke_width(2)))
            .map_err(plot_err)?
            .label("GT query trajectory")
            .legend(|(a, b)| PathElement::new(vec![(a, b), (a + 18, b)], BLACK.stroke_width(2)));
        let red = RGBColor(230, 40, 40);
        for run in &input.runs {
            let est: Vec<((f64, f64), Option<(f64, f64)>)> = run
                .results
                .iter()
                .filter_map(|r| {
                    let e = r.world_from_camera?.translation.vector;
                    Some(((e.x, e.y), input.gt.get(r.frame).map(|g| (g.translation.vector.x, g.translation.vector.y))))
                })
                .collect();
            chart
                .draw_series(est.iter().filter_map(|(e, g)| g.map(|g| PathElement::new(vec![g, *e], red.stroke_width(1)))))
                .map_err(plot_err)?;
            let col = RGBColor(run.colour[0], run.colour[1], run.colour[2]);
            chart
                .draw_series(est.iter().map(|(e, _)| Circle::new(*e, 3, col.filled())))
                .map_err(plot_err)?
                .label(run.label.clone())
                .legend(move |(a, b)| Circle::new((a + 9, b), 3, col.filled()));
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        Ok(())
    })
}

/// Recall (share of all queries) against the translation threshold, 0..5 m, one curve per run.
pub fn recall_png(runs: &[Run<'_>]) -> Result<RgbImage> {
    render(700, 450, |root| {
        root.fill(&WHITE).map_err(plot_err)?;
        let mut chart = ChartBuilder::on(root)
            .caption("Recall against the translation threshold", (FONT, 18))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..5.0, 0.0..1.0)
            .map_err(plot_err)?;
        chart.configure_mesh().x_desc("threshold (m)").y_desc("recall (all queries)").label_style((FONT, 13)).draw().map_err(plot_err)?;
        for run in runs {
            let col = RGBColor(run.colour[0], run.colour[1], run.colour[2]);
            chart
                .draw_series(LineSeries::new(recall_curve(run.scores, 5.0, 200), col.stroke_width(2)))
                .map_err(plot_err)?
                .label(run.label.clone())
                .legend(move |(a, b)| PathElement::new(vec![(a, b), (a + 18, b)], col.stroke_width(2)));
        }
        legend(&mut chart, SeriesLabelPosition::LowerRight)?;
        Ok(())
    })
}

/// Query (left) and map image (right) side by side with a line per inlier correspondence.
pub fn matches_png(ex: &MatchExample) -> Result<RgbImage> {
    let (w, h) = (ex.query.width() + ex.reference.width(), ex.query.height().max(ex.reference.height()));
    let mut img = RgbImage::new(w, h);
    image::imageops::overlay(&mut img, &ex.query, 0, 0);
    image::imageops::overlay(&mut img, &ex.reference, ex.query.width() as i64, 0);
    let off = ex.query.width() as f64;
    let mut buf = img.into_raw();
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        // Cycle a few bright colours so neighbouring lines can be told apart.
        let cols = [RGBColor(0, 255, 0), RGBColor(255, 255, 0), RGBColor(0, 255, 255), RGBColor(255, 128, 0)];
        for (k, (a, b)) in ex.pairs.iter().enumerate() {
            let p = |x: f64, y: f64| (x.round() as i32, y.round() as i32);
            root.draw(&PathElement::new(vec![p(a.x, a.y), p(b.x + off, b.y)], cols[k % 4].stroke_width(1))).map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    RgbImage::from_raw(w, h, buf).context("plot: buffer size")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pairing::BaselineRule;

    #[test]
    fn matches_are_drawn_between_the_two_images() {
        let q = RgbImage::from_pixel(40, 20, image::Rgb([10, 10, 10]));
        let r = RgbImage::from_pixel(40, 20, image::Rgb([200, 200, 200]));
        let ex = MatchExample {
            query: q,
            reference: r,
            pairs: vec![(nalgebra::Point2::new(5.0, 10.0), nalgebra::Point2::new(5.0, 10.0))],
            caption: String::new(),
        };
        let img = matches_png(&ex).expect("plot");
        assert_eq!(img.dimensions(), (80, 20));
        // The line runs along row 10 from x = 5 to x = 45, in green.
        assert_eq!(img.get_pixel(25, 10).0, [0, 255, 0]);
        assert_eq!(img.get_pixel(25, 2).0, [10, 10, 10]);
        assert_eq!(img.get_pixel(60, 2).0, [200, 200, 200]);
    }

    #[test]
    fn an_empty_baseline_report_is_an_error_not_a_blank_plot() {
        let r = BaselineReport { rule: BaselineRule::default(), reports: vec![] };
        assert!(baseline_curve_png(&r).is_err());
    }
}

#[cfg(test)]
mod stats_chart_tests {
    use std::collections::HashMap;

    use ksi_dataset::stats::ClassStats;

    use super::*;

    #[test]
    fn stats_chart_has_a_bar_per_counted_class_and_a_legend_swatch_per_class() {
        let mut st = ksi_dataset::Stats::default();
        for (c, m, n) in
            [(Class::Trunk, "march", 40), (Class::Trunk, "september", 30), (Class::Pole, "march", 12), (Class::Pipe, "september", 2)]
        {
            st.cells.insert((c, m.to_string()), ClassStats { images: 1, instances: n, pixels: 100 });
        }
        st.images.insert("march".into(), 3);
        st.images.insert("september".into(), 3);
        let img = stats_png(&st).expect("chart");
        assert_eq!(img.dimensions(), (560 + 90 * 2, 380));
        let mut colours: HashMap<[u8; 3], usize> = HashMap::new();
        for p in img.pixels() {
            *colours.entry(p.0).or_default() += 1;
        }
        let px = |c: Class| colours.get(&c.colour()).copied().unwrap_or(0);
        // The legend swatch is 11 x 11 pixels; a counted class also has bars, taller for more.
        for c in Class::ALL {
            assert!(px(c) >= 100, "{c:?}: legend swatch missing ({} px)", px(c));
        }
        for c in [Class::Building, Class::Robot, Class::Vehicle] {
            assert!(px(c) < 200, "{c:?} has no instances but {} px", px(c));
        }
        assert!(px(Class::Trunk) > px(Class::Pole) && px(Class::Pole) > px(Class::Pipe) && px(Class::Pipe) > px(Class::Vehicle));
        // The same chart written to a file.
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("stats.png");
        assert_eq!(write_stats_png(&st, &p).expect("write"), img.dimensions());
        assert_eq!(image::open(&p).expect("decode").to_rgb8(), img);
    }
}
