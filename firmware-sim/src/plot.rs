//! SVG plots (plotters, SVG backend only): tyre reactions against tilt (paper Figures 16, 19,
//! 20) and against heading (Figures 9, 18), simulated solid, kernel thin.

use std::path::Path;

use plotters::prelude::*;

use crate::error::SimError;
use crate::iso::IsoResult;
use crate::sweep::Sweep;

const TYRE_COLOURS: [RGBColor; 4] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
];
const TYRE_NAMES: [&str; 4] = ["FR", "FL", "RR", "RL"];

/// One line.
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Colour.
    pub colour: RGBColor,
    /// Thin (reference) or thick (simulated).
    pub thin: bool,
    /// Points.
    pub points: Vec<(f64, f64)>,
}

fn light(c: RGBColor) -> RGBColor {
    RGBColor(
        ((u16::from(c.0) + 255) / 2) as u8,
        ((u16::from(c.1) + 255) / 2) as u8,
        ((u16::from(c.2) + 255) / 2) as u8,
    )
}

fn plot_err(e: impl std::fmt::Display) -> SimError {
    SimError::Output(format!("plot: {e}"))
}

/// A line chart written to `path`.
pub fn line_chart(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    markers: &[(f64, String)],
) -> Result<(), SimError> {
    let pts = series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| p.1.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if x0 >= x1 {
        x1 = x0 + 1.0;
    }
    if y0 >= y1 {
        y1 = y0 + 1.0;
    }
    let pad = 0.05 * (y1 - y0);
    let root = SVGBackend::new(path, (900, 540)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, (y0 - pad).min(0.0)..(y1 + pad))
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .draw()
        .map_err(plot_err)?;
    for s in series {
        let style = ShapeStyle::from(&s.colour).stroke_width(if s.thin { 1 } else { 2 });
        let colour = s.colour;
        chart
            .draw_series(LineSeries::new(
                s.points.iter().copied().filter(|p| p.1.is_finite()),
                style,
            ))
            .map_err(plot_err)?
            .label(s.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour));
    }
    for (x, label) in markers {
        chart
            .draw_series(LineSeries::new(
                vec![(*x, y0 - pad), (*x, y1 + pad)],
                ShapeStyle::from(&BLACK.mix(0.4)).stroke_width(1),
            ))
            .map_err(plot_err)?
            .label(label.clone())
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.mix(0.4)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(plot_err)?;
    root.present().map_err(plot_err)?;
    Ok(())
}

/// Reactions against tilt for one ISO run (and, in configuration C, the axle angle).
pub fn iso_plot(dir: &Path, r: &IsoResult) -> Result<(), SimError> {
    let mut series = Vec::new();
    for i in 0..4 {
        series.push(Series {
            label: format!("{} sim", TYRE_NAMES[i]),
            colour: TYRE_COLOURS[i],
            thin: false,
            points: r.curve.iter().map(|p| (p.tilt_deg, p.sim_n[i])).collect(),
        });
        series.push(Series {
            label: format!("{} kernel", TYRE_NAMES[i]),
            colour: light(TYRE_COLOURS[i]),
            thin: true,
            points: r
                .curve
                .iter()
                .map(|p| (p.tilt_deg, p.kernel_n[i].max(0.0)))
                .collect(),
        });
    }
    let mut markers = Vec::new();
    if let Some(c) = r.critical_tilt_deg {
        markers.push((c, format!("critical {c:.2}°")));
    }
    if let Some(p) = r.paper_measured_deg {
        markers.push((p, format!("paper {p:.2}°")));
    }
    if let Some(s) = r.stop_contact_deg {
        markers.push((s, format!("axle stop {s:.2}°")));
    }
    let title = format!(
        "ISO 22915-14 Test {} ({} pivot{}{}): tyre reactions vs tilt",
        r.test,
        r.pivot.name(),
        if r.label.is_empty() { "" } else { ", " },
        r.label
    );
    line_chart(
        &dir.join(format!("{}.svg", r.slug())),
        &title,
        "platform tilt (deg)",
        "normal reaction (N)",
        &series,
        &markers,
    )?;
    if r.pivot == crate::plant::PivotConfig::Stops && r.test == 4 {
        let axle = vec![
            Series {
                label: "axle angle (deg)".into(),
                colour: BLACK,
                thin: false,
                points: r.curve.iter().map(|p| (p.tilt_deg, p.axle_deg)).collect(),
            },
            Series {
                label: "chassis to platform (deg)".into(),
                colour: TYRE_COLOURS[1],
                thin: false,
                points: r
                    .curve
                    .iter()
                    .map(|p| (p.tilt_deg, p.chassis_to_platform_deg))
                    .collect(),
            },
        ];
        line_chart(
            &dir.join(format!("{}-axle.svg", r.slug())),
            "Test 4, configuration C: rear axle articulation (paper Fig. 20a)",
            "platform tilt (deg)",
            "angle (deg)",
            &axle,
            &markers,
        )?;
    }
    Ok(())
}

/// Reactions against heading.
pub fn sweep_plot(path: &Path, sw: &Sweep) -> Result<(), SimError> {
    let mut series = Vec::new();
    for i in 0..4 {
        series.push(Series {
            label: format!("{} sim", TYRE_NAMES[i]),
            colour: TYRE_COLOURS[i],
            thin: false,
            points: sw
                .points
                .iter()
                .map(|p| (p.heading_deg, p.sim_n[i]))
                .collect(),
        });
        series.push(Series {
            label: format!("{} kernel", TYRE_NAMES[i]),
            colour: light(TYRE_COLOURS[i]),
            thin: true,
            points: sw
                .points
                .iter()
                .map(|p| (p.heading_deg, p.kernel_n[i].max(0.0)))
                .collect(),
        });
    }
    let s = &sw.spec;
    line_chart(
        path,
        &format!(
            "Reactions vs heading at {:.1}° tilt (boom {:.0}°, {:.2} m, {:.0} kg, {} pivot; paper β = 360° − β)",
            s.tilt_deg, s.boom_angle_deg, s.extension_m, s.payload_kg, s.pivot.name()
        ),
        "heading beta (deg, this project's convention)",
        "normal reaction (N)",
        &series,
        &[],
    )
}
