//! PNG plots: size, content, degenerate data, speed, and rendering with no system fonts.

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use lwrd::record::plot::{
    Figure, Histogram, Panel, PlotError, Series, write_histogram_png, write_png,
};

/// A fresh directory for one test's files, under Cargo's scratch directory.
fn out_dir(test: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("record_plot").join(test);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A decoded 8-bit RGB image.
struct Image {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

impl Image {
    fn read(path: &Path) -> Self {
        let bytes = std::fs::read(path).unwrap();
        // The signature and the IHDR chunk, by hand: a PNG of the requested size.
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
        assert_eq!(&bytes[12..16], b"IHDR");
        let width = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
        let height = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
        // And the whole file through a decoder.
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
        let mut rgb = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut rgb).unwrap();
        assert_eq!((info.width, info.height), (width, height));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        rgb.truncate(info.buffer_size());
        Self { width, height, rgb }
    }

    fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    fn colours(&self) -> usize {
        self.rgb.chunks_exact(3).collect::<HashSet<_>>().len()
    }

    /// Pixels of rows `rows` that are nearly black (text).
    fn dark_pixels(&self, rows: std::ops::Range<u32>) -> usize {
        rows.flat_map(|y| (0..self.width).map(move |x| (x, y)))
            .filter(|&(x, y)| self.pixel(x, y).iter().all(|&c| c < 90))
            .count()
    }

    /// Pixels of rows `rows` and columns `columns` whose colour is close to `rgb`.
    fn pixels_near(
        &self,
        rows: std::ops::Range<u32>,
        columns: std::ops::Range<u32>,
        rgb: [u8; 3],
    ) -> usize {
        rows.flat_map(|y| columns.clone().map(move |x| (x, y)))
            .filter(|&(x, y)| {
                let p = self.pixel(x, y);
                (0..3).all(|c| p[c].abs_diff(rgb[c]) < 30)
            })
            .count()
    }
}

fn linspace(t0: f64, t1: f64, n: usize) -> Vec<f64> {
    (0..n).map(|i| t0 + (t1 - t0) * i as f64 / (n - 1) as f64).collect()
}

/// The figure the paper's simulations draw: errors, a NaN-holed series, energies on a log axis.
fn paper_like_figure(n: usize) -> Figure {
    let t = linspace(0.0, 10.0, n);
    let decay = |k: f64, w: f64, phase: f64| -> Vec<f64> {
        t.iter().map(|&t| 0.05 * (-k * t).exp() * (w * t + phase).sin()).collect()
    };
    let mut holed: Vec<f64> = t.iter().map(|&t| 0.02 * (1.3 * t).cos()).collect();
    for v in &mut holed[n / 3..n / 3 + n / 20] {
        *v = f64::NAN;
    }
    holed[n / 2] = f64::INFINITY;
    let energy = |k: f64, e0: f64| -> Vec<f64> {
        t.iter()
            .map(|&t| {
                let disturbance = if (4.0..6.0).contains(&t) { 1e-3 } else { 0.0 };
                e0 * (-k * t).exp() + disturbance
            })
            .collect()
    };
    let mut energy_with_zero = energy(2.0, 0.1);
    energy_with_zero[n - 1] = 0.0;
    Figure {
        title: "Hierarchical impedance tracking: 3 levels, disturbance at 4-6 s".into(),
        x_label: "time [s]".into(),
        panels: vec![
            Panel {
                title: "Level 1: TCP position".into(),
                y_label: "x error [m]".into(),
                series: vec![
                    Series::new("x", t.clone(), decay(0.5, 3.0, 0.0)),
                    Series::new("y", t.clone(), decay(0.7, 2.0, 1.0)),
                    Series::new("z", t.clone(), decay(0.3, 5.0, 2.0)),
                ],
                shaded: vec![(4.0, 6.0)],
                hlines: vec![0.0],
                log_y: false,
            },
            Panel {
                title: "Level 2: orientation (a gap of NaN, one inf)".into(),
                y_label: "θ error [rad]".into(),
                series: vec![
                    Series::new("about x", t.clone(), holed),
                    Series::new("about y", t.clone(), decay(1.0, 1.0, 0.5)),
                ],
                shaded: vec![(4.0, 6.0)],
                hlines: vec![],
                log_y: false,
            },
            Panel {
                title: "Level energies".into(),
                y_label: "energy [J]".into(),
                series: vec![
                    Series::new("level 1", t.clone(), energy(1.0, 2.0)),
                    Series::new("level 2", t.clone(), energy_with_zero),
                    Series::new("level 3 (null space)", t.clone(), energy(0.5, 0.01)),
                ],
                shaded: vec![(4.0, 6.0)],
                hlines: vec![],
                log_y: true,
            },
        ],
    }
}

#[test]
fn three_panel_figure_is_a_png_of_the_requested_size_with_text_and_curves() {
    let dir = out_dir("three_panels");
    let path = dir.join("figure.png");
    let figure = paper_like_figure(5_000);
    write_png(&figure, &path, 1000, 260).unwrap();

    let image = Image::read(&path);
    assert_eq!((image.width, image.height), (1000, 3 * 260));
    // Anti-aliased text, three colours of curves, grey shading, grid: many colours.
    let colours = image.colours();
    assert!(colours > 50, "only {colours} distinct colours");
    // The figure title is dark text in the top strip.
    let title_ink = image.dark_pixels(0..40);
    assert!(title_ink > 200, "{title_ink} dark pixels in the title strip");
    // The first three palette colours are drawn in the first panel.
    for rgb in [[31, 119, 180], [255, 127, 14], [44, 160, 44]] {
        let n = image.pixels_near(40..260, 0..1000, rgb);
        assert!(n > 100, "{n} pixels near {rgb:?} in the first panel");
    }
}

#[test]
fn empty_and_degenerate_figures_render_with_a_note() {
    let dir = out_dir("empty");
    // No panels at all.
    let path = dir.join("no-panels.png");
    write_png(&Figure::default(), &path, 600, 200).unwrap();
    let image = Image::read(&path);
    assert_eq!((image.width, image.height), (600, 200));
    assert!(image.dark_pixels(0..200) > 50, "frame and note drawn");

    // Panels whose series are empty, all NaN, infinite, constant, a single point, or
    // non-positive on a log axis; mismatched lengths.
    let t = linspace(0.0, 1.0, 50);
    let figure = Figure {
        title: "degenerate".into(),
        x_label: "time [s]".into(),
        panels: vec![
            Panel {
                title: "nothing finite".into(),
                y_label: "a".into(),
                series: vec![
                    Series::new("empty", vec![], vec![]),
                    Series::new("nan", t.clone(), vec![f64::NAN; 50]),
                    Series::new("inf", t.clone(), vec![f64::NEG_INFINITY; 50]),
                ],
                ..Panel::default()
            },
            Panel {
                title: "constant, one point, short y".into(),
                y_label: "b".into(),
                series: vec![
                    Series::new("constant", t.clone(), vec![7.0; 50]),
                    Series::new("one point", vec![0.5], vec![7.1]),
                    Series::new("short y", t.clone(), vec![6.9; 10]),
                ],
                shaded: vec![(f64::NAN, 1.0), (0.8, 0.2), (-5.0, 0.1)],
                hlines: vec![f64::NAN],
                log_y: false,
            },
            Panel {
                title: "log axis, nothing positive".into(),
                y_label: "c".into(),
                series: vec![Series::new("zeros", t.clone(), vec![0.0; 50])],
                log_y: true,
                ..Panel::default()
            },
            Panel {
                title: "huge values".into(),
                y_label: "d".into(),
                series: vec![Series::new("1e300", t.clone(), vec![1e300; 50])],
                ..Panel::default()
            },
        ],
    };
    let path = dir.join("degenerate.png");
    write_png(&figure, &path, 700, 150).unwrap();
    let image = Image::read(&path);
    assert_eq!((image.width, image.height), (700, 600));

    // All samples at one instant.
    let figure = Figure {
        panels: vec![Panel {
            series: vec![Series::new("", vec![3.0; 4], vec![1.0, 2.0, 3.0, 4.0])],
            ..Panel::default()
        }],
        ..Figure::default()
    };
    write_png(&figure, &dir.join("one-instant.png"), 400, 200).unwrap();
}

#[test]
fn long_series_are_decimated_and_render_fast() {
    let dir = out_dir("long");
    let n = 100_000;
    let mut figure = paper_like_figure(n);
    // A one-sample spike must survive decimation.
    let spike = &mut figure.panels[0].series[0].y;
    spike[n / 4 + 7] = 0.2;
    let path = dir.join("long.png");
    let start = Instant::now();
    write_png(&figure, &path, 1200, 300).unwrap();
    let elapsed = start.elapsed();
    println!("3 panels, 8 series of {n} points: {elapsed:?}");
    assert!(elapsed.as_secs_f64() < 5.0, "took {elapsed:?}");
    let image = Image::read(&path);
    assert_eq!((image.width, image.height), (1200, 900));
    // The spike is the top of the first panel's y range: blue pixels near its top edge, a
    // quarter of the way along (left of the legend).
    let blue = image.pixels_near(40..95, 100..600, [31, 119, 180]);
    assert!(blue > 3, "{blue} blue pixels where the spike peaks");
}

#[test]
fn histogram_renders_and_checks_its_bins() {
    let dir = out_dir("histogram");
    let edges = linspace(0.0, 1200.0, 121);
    let counts: Vec<u64> = (0..120)
        .map(|i| {
            let x = (i as f64 - 20.0) / 6.0;
            (1e6 * (-0.5 * x * x).exp()) as u64 + if i % 17 == 0 { 1 } else { 0 }
        })
        .collect();
    let mut histogram = Histogram {
        title: "cycle latency, 1 000 000 cycles".into(),
        x_label: "latency [us]".into(),
        y_label: "cycles".into(),
        edges,
        counts,
        log_y: true,
        vlines: vec![1000.0],
    };
    let path = dir.join("latency.png");
    write_histogram_png(&histogram, &path, 800, 400).unwrap();
    let image = Image::read(&path);
    assert_eq!((image.width, image.height), (800, 400));
    assert!(image.colours() > 20);

    histogram.log_y = false;
    write_histogram_png(&histogram, &dir.join("latency-linear.png"), 800, 400).unwrap();
    let empty = Histogram::default();
    write_histogram_png(&empty, &dir.join("empty.png"), 400, 300).unwrap();

    histogram.edges.pop();
    let err = write_histogram_png(&histogram, &dir.join("bad.png"), 800, 400).unwrap_err();
    assert!(matches!(err, PlotError::Bins { .. }), "{err}");
    assert!(err.to_string().contains("bad.png"), "{err}");
}

#[test]
fn errors_name_the_file() {
    let dir = out_dir("errors");
    let figure = paper_like_figure(100);
    let missing = dir.join("no-such-dir").join("figure.png");
    let err = write_png(&figure, &missing, 800, 200).unwrap_err();
    assert!(matches!(err, PlotError::Write { .. }), "{err}");
    assert!(err.to_string().contains("no-such-dir"), "{err}");

    let err = write_png(&figure, &dir.join("tiny.png"), 50, 200).unwrap_err();
    assert!(matches!(err, PlotError::Size { .. }), "{err}");
    let err = write_png(&figure, &dir.join("flat.png"), 800, 20).unwrap_err();
    assert!(matches!(err, PlotError::Size { .. }), "{err}");
}

/// Runs itself again with fontconfig pointed nowhere and checks, from inside the rendering
/// process, that no font library or font file was ever mapped.
#[test]
fn renders_with_no_system_font_lookup() {
    const CHILD: &str = "LWRD_PLOT_NO_FONTS_CHILD";
    if std::env::var_os(CHILD).is_none() {
        let output = std::process::Command::new(std::env::current_exe().unwrap())
            .args(["record_plot::renders_with_no_system_font_lookup", "--exact", "--nocapture"])
            .env(CHILD, "1")
            .env("FONTCONFIG_FILE", "/nonexistent/fonts.conf")
            .env("FONTCONFIG_PATH", "/nonexistent")
            .env("XDG_DATA_DIRS", "/nonexistent")
            .env("XDG_DATA_HOME", "/nonexistent")
            .env("HOME", "/nonexistent")
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(
            output.status.success() && stdout.contains("1 passed"),
            "child failed:\n{stdout}\n{}",
            String::from_utf8_lossy(&output.stderr)
        );
        return;
    }
    let dir = out_dir("no_fonts");
    let path = dir.join("figure.png");
    write_png(&paper_like_figure(2_000), &path, 900, 220).unwrap();
    let image = Image::read(&path);
    assert!(image.dark_pixels(0..40) > 200, "title text rendered");
    if cfg!(target_os = "linux") {
        let maps = std::fs::read_to_string("/proc/self/maps").unwrap();
        for needle in ["fontconfig", "freetype", ".ttf", ".otf", "/fonts/"] {
            assert!(!maps.contains(needle), "{needle} mapped into the process:\n{maps}");
        }
    }
}
