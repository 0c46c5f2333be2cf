//! The setup image: the setup frame with what setup found drawn on it (the region of
//! interest, the clamp block, the root, the rest axis and +w, the followed line, the tip)
//! and a legend giving each part's value and confidence. `beamscope setup` writes it; each
//! run's folder and the report carry it.

use crate::extract::preview::Preview;
use crate::footage::Frame;
use plotters::prelude::*;
use std::path::Path;

const ROI: RGBColor = RGBColor(230, 200, 40);
const BLOCK: RGBColor = RGBColor(40, 200, 230);
const AXIS: RGBColor = RGBColor(70, 110, 255);
const W_DIR: RGBColor = RGBColor(220, 60, 220);
const LINE: RGBColor = RGBColor(235, 40, 40);
const ROOT: RGBColor = RGBColor(40, 200, 60);
const TIP: RGBColor = RGBColor(255, 150, 20);

/// Rows of the legend strip under the frame, px.
const LEGEND_ROW_PX: u32 = 17;

/// The frame in grey, stretched between its 1st and 99.5th percentiles (a dim or 12-bit
/// frame is shown in full contrast).
fn grey_rgb(frame: &Frame) -> Vec<u8> {
    let v = frame.to_unit_f32();
    let mut sorted: Vec<f32> = v.iter().step_by(7).copied().collect();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let lo = sorted[sorted.len() / 100];
    let hi = sorted[(sorted.len() * 995 / 1000).min(sorted.len() - 1)].max(lo + 1e-6);
    v.iter()
        .flat_map(|&x| {
            let g = (((x - lo) / (hi - lo)).clamp(0.0, 1.0) * 255.0) as u8;
            [g, g, g]
        })
        .collect()
}

fn pt(p: [f64; 2]) -> (i32, i32) {
    (p[0].round() as i32, p[1].round() as i32)
}

/// Writes the annotated setup frame as a PNG at `out` (atomically).
pub fn write(frame: &Frame, p: &Preview, out: &Path) -> anyhow::Result<()> {
    super::plot::register_font();
    let (w, h) = (frame.width as u32, frame.height as u32);
    let legend_rows = p.findings.len() as u32 + 2;
    let total_h = h + legend_rows * LEGEND_ROW_PX + 6;
    let mut rgb = vec![30u8; (w * total_h * 3) as usize];
    rgb[..(w * h * 3) as usize].copy_from_slice(&grey_rgb(frame));
    {
        let area = BitMapBackend::with_buffer(&mut rgb, (w, total_h)).into_drawing_area();
        let su = &p.setup;
        let c = &su.clamp;
        let thick = ((w.max(h) as f64 / 500.0).ceil() as u32).max(1);
        if let Some(r) = p.roi_px {
            area.draw(&Rectangle::new(
                [pt([r[0], r[1]]), pt([r[2], r[3]])],
                ROI.stroke_width(thick),
            ))?;
        }
        if c.block.is_some() {
            let b = c.window(0.0);
            area.draw(&Rectangle::new(
                [pt([b[0], b[1]]), pt([b[2], b[3]])],
                BLOCK.stroke_width(thick),
            ))?;
        }
        // the rest axis as far as the line reaches (or a quarter of the frame)
        let reach = p
            .centreline_px
            .last()
            .map(|q| (q[0] - c.root[0]).hypot(q[1] - c.root[1]))
            .unwrap_or(0.25 * w.max(h) as f64)
            .max(40.0);
        let axis_end = [c.root[0] + reach * c.axis[0], c.root[1] + reach * c.axis[1]];
        area.draw(&PathElement::new(
            vec![pt(c.root), pt(axis_end)],
            AXIS.stroke_width(thick),
        ))?;
        let wl = 0.15 * reach.max(100.0);
        let w_end = [c.root[0] + wl * c.w_dir[0], c.root[1] + wl * c.w_dir[1]];
        area.draw(&PathElement::new(
            vec![pt(c.root), pt(w_end)],
            W_DIR.stroke_width(thick),
        ))?;
        let font = (super::plot::FAMILY, 14).into_font();
        area.draw(&Text::new(
            "+w",
            (pt(w_end).0 + 3, pt(w_end).1 - 7),
            font.clone().color(&W_DIR),
        ))?;
        if p.centreline_px.len() > 1 {
            area.draw(&PathElement::new(
                p.centreline_px.iter().map(|&q| pt(q)).collect::<Vec<_>>(),
                LINE.stroke_width(thick),
            ))?;
        }
        let r = 3 + 2 * thick as i32;
        area.draw(&Circle::new(pt(c.root), r, ROOT.stroke_width(thick)))?;
        if let Some(t) = p.tip_px {
            area.draw(&Circle::new(pt(t), r, TIP.stroke_width(thick)))?;
        }
        legend(&area, p, h, &font)?;
        area.present()?;
    }
    let img = image::RgbImage::from_raw(w, total_h, rgb)
        .ok_or_else(|| anyhow::anyhow!("the setup image's buffer has the wrong size"))?;
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)?;
    crate::io::write_atomic(out, &png)
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", out.display()))?;
    Ok(())
}

/// Each part's colour, value and confidence, one row each, under the frame.
fn legend(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    p: &Preview,
    top: u32,
    font: &FontDesc,
) -> anyhow::Result<()> {
    let colour = |part: &str| match part {
        "clamp" => BLOCK,
        "root" => ROOT,
        "rest axis" => AXIS,
        "line" => LINE,
        "tip" => TIP,
        _ => RGBColor(220, 220, 220),
    };
    let mut y = top as i32 + 4;
    let mut row = |text: String, c: RGBColor| -> anyhow::Result<()> {
        area.draw(&Rectangle::new([(6, y + 3), (16, y + 13)], c.filled()))?;
        area.draw(&Text::new(text, (22, y), font.clone().color(&WHITE)))?;
        y += LEGEND_ROW_PX as i32;
        Ok(())
    };
    for f in &p.findings {
        row(
            format!("{}: {} — confidence {:.2}", f.part, f.value, f.confidence),
            colour(&f.part),
        )?;
    }
    row(
        format!(
            "+w (magenta); method {:?} at sigma {:.2} px",
            p.method_used, p.sigma_px
        )
        .to_lowercase(),
        W_DIR,
    )?;
    let hints = if p.hints_used.is_empty() {
        "hints: none".to_string()
    } else {
        format!("hints: {}", p.hints_used.join("; "))
    };
    row(hints, ROI)?;
    Ok(())
}
