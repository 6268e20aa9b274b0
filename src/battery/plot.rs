//! `battery measure --plot FILE.svg|FILE.png`: the measured power trace (with its mean and p95)
//! and the predicted discharge of the pack in the nominal and the worst case against the
//! required minutes, drawn with plotters: its SVG backend or its bitmap backend, the text set in
//! a TrueType font (DejaVu Sans, Debian's fonts-dejavu-core) through ab_glyph.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::measure::{Prediction, Sample, Stats};

/// The picture's size, pixels.
const SIZE: (u32, u32) = (900, 640);

/// Where Debian and Ubuntu keep the font the plots' text is set in.
pub const FONT: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// Sets the plots' text in `font` (the bytes of a TrueType file): both backends measure their
/// text with it.
fn use_font(font: &'static [u8]) -> Result<(), String> {
    plotters::style::register_font("sans-serif", FontStyle::Normal, font)
        .map_err(|_| "the font is not a TrueType or OpenType font".to_string())
}

/// The SVG text of the plot, its text measured with `font`.
pub fn svg(samples: &[Sample], stats: &Stats, p: &Prediction, font: &'static [u8]) -> Result<String, String> {
    use_font(font)?;
    let mut buf = String::new();
    draw(SVGBackend::with_string(&mut buf, SIZE).into_drawing_area(), samples, stats, p)
        .map_err(|e| format!("drawing the plot: {e}"))?;
    Ok(buf)
}

/// The plot as a picture, its text set in `font` (the bytes of a TrueType file).
pub fn png(samples: &[Sample], stats: &Stats, p: &Prediction, font: &'static [u8]) -> Result<image::RgbImage, String> {
    use_font(font)?;
    let mut buf = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    draw(BitMapBackend::with_buffer(&mut buf, SIZE).into_drawing_area(), samples, stats, p)
        .map_err(|e| format!("drawing the plot: {e}"))?;
    image::RgbImage::from_raw(SIZE.0, SIZE.1, buf).ok_or_else(|| "the picture's buffer has the wrong size".into())
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    samples: &[Sample],
    stats: &Stats,
    p: &Prediction,
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(320);

    let t_max = stats.seconds.max(1.0);
    let w_max = (stats.max_w * 1.2).max(1.0);
    let mut power = ChartBuilder::on(&top)
        .caption("VDD_IN power (measured)", ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(32)
        .y_label_area_size(48)
        .build_cartesian_2d(0.0..t_max, 0.0..w_max)?;
    power.configure_mesh().x_desc("time (s)").y_desc("power (W)").draw()?;
    power
        .draw_series(LineSeries::new(samples.iter().map(|s| (s.t_s, s.power_w)), &BLUE))?
        .label("VDD_IN")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], BLUE));
    for (value, name, colour) in [(stats.mean_w, "mean", GREEN), (stats.p95_w, "p95", RED)] {
        power
            .draw_series(LineSeries::new([(0.0, value), (t_max, value)], colour))?
            .label(format!("{name} {value:.2} W"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour));
    }
    power.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;

    let m_max = (p.nominal_runtime_min.max(p.required_min + p.margin_min) * 1.1).max(1.0);
    let mut pack = ChartBuilder::on(&bottom)
        .caption("usable energy left (predicted)", ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(32)
        .y_label_area_size(48)
        .build_cartesian_2d(0.0..m_max, 0.0..100.0)?;
    pack.configure_mesh().x_desc("minutes").y_desc("% of usable energy").draw()?;
    for (minutes, name, colour) in [(p.nominal_runtime_min, "nominal", GREEN), (p.worst_runtime_min, "worst case", RED)]
    {
        pack.draw_series(LineSeries::new([(0.0, 100.0), (minutes, 0.0)], colour))?
            .label(format!("{name}: {minutes:.0} min"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], colour));
    }
    let need = p.required_min + p.margin_min;
    pack.draw_series(LineSeries::new([(p.required_min, 0.0), (p.required_min, 100.0)], BLACK))?
        .label(format!("required {:.0} min", p.required_min))
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], BLACK));
    pack.draw_series(LineSeries::new([(need, 0.0), (need, 100.0)], BLACK.mix(0.4)))?
        .label(format!("+ margin: {need:.0} min"))
        .legend(|(x, y)| PathElement::new([(x, y), (x + 18, y)], BLACK.mix(0.4)));
    pack.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    root.present()?;
    Ok(())
}
