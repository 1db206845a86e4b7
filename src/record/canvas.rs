//! The plots' drawing backend: plotters' RGB bitmap backend with its own text renderer.
//!
//! plotters' `ab_glyph` text path places every glyph at the pen position without the
//! glyph's left side bearing: narrow letters drift left and letters with a negative bearing
//! overlap their neighbours (`[J]` reads as `[ ]`). [`Canvas`] passes everything to
//! [`BitMapBackend`] except text, which it lays out itself with `ab_glyph` from the
//! embedded font: advances and kerning exactly as plotters measures them (so legend boxes
//! and label areas still fit), each glyph's outline at its true offset with sub-pixel pen
//! positions, the caps centred in plotters' text box, and plotters' anchors and rotations.
//!
//! Paths (the curves, grid and legend lines) are drawn anti-aliased, as the union of
//! round-capped segments: plotters turns a path wider than a pixel into one polygon with
//! mitred joins, whose miters shoot far past a sharp reversal (a one-sample spike drew a
//! line through the next panel).

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use plotters::prelude::BitMapBackend;
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingBackend, DrawingErrorKind,
};

/// A [`BitMapBackend`] that draws all text in `font`.
pub(super) struct Canvas<'a> {
    bitmap: BitMapBackend<'a>,
    font: &'static FontRef<'static>,
}

impl<'a> Canvas<'a> {
    /// Draws into `rgb` (`width · height · 3` bytes).
    pub(super) fn new(
        rgb: &'a mut [u8],
        (width, height): (u32, u32),
        font: &'static FontRef<'static>,
    ) -> Self {
        Self { bitmap: BitMapBackend::with_buffer(rgb, (width, height)), font }
    }

    /// Width (sum of advances and kerning, as plotters measures it) and height (plotters'
    /// `size / 1.24`) of `text`.
    fn layout_size(&self, text: &str, size: f64) -> (u32, u32) {
        let font = self.font.as_scaled(PxScale::from(size as f32));
        let mut width = 0.0_f32;
        let mut previous = None;
        for c in text.chars() {
            let id = font.glyph_id(c);
            if let Some(p) = previous {
                width += font.kern(p, id);
            }
            width += font.h_advance(id);
            previous = Some(id);
        }
        (width.max(0.0) as u32, (size / 1.24) as u32)
    }
}

impl DrawingBackend for Canvas<'_> {
    type ErrorType = <BitMapBackend<'static> as DrawingBackend>::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.bitmap.get_size()
    }

    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.bitmap.ensure_prepared()
    }

    fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.bitmap.present()
    }

    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.bitmap.draw_pixel(point, color)
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.bitmap.draw_line(from, to, style)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.bitmap.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        let color = style.color();
        let width = style.stroke_width();
        if color.alpha == 0.0 || width == 0 {
            return Ok(());
        }
        let points: Vec<BackendCoord> = path.into_iter().collect();
        let Some(coverage) = Coverage::of_polyline(&points, f64::from(width), self.get_size())
        else {
            return Ok(());
        };
        coverage.blend(&mut self.bitmap, color)
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.bitmap.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.bitmap.fill_polygon(vert, style)
    }

    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        (iw, ih): (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.bitmap.blit_bitmap(pos, (iw, ih), src)
    }

    fn estimate_text_size<TStyle: BackendTextStyle>(
        &self,
        text: &str,
        style: &TStyle,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        Ok(self.layout_size(text, style.size()))
    }

    fn draw_text<TStyle: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &TStyle,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        let color = style.color();
        if color.alpha == 0.0 || text.is_empty() {
            return Ok(());
        }
        let size = style.size();
        let (width, height) = self.layout_size(text, size);
        let (width, height) = (width as i32, height as i32);
        // The anchor's offset of the text box, as plotters' default text path does it.
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Center => -width / 2,
            HPos::Right => -width,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let scale = PxScale::from(size as f32);
        let font = self.font.as_scaled(scale);
        // Baseline such that capitals sit centred in the box.
        let cap = self
            .font
            .outline_glyph(font.scaled_glyph('H'))
            .map_or(0.7 * scale.y, |h| -h.px_bounds().min.y);
        let baseline = (height as f32 + cap) / 2.0;
        let transform = style.transform();
        let (canvas_w, canvas_h) = self.get_size();
        let mut result = Ok(());
        let mut pen = 0.0_f32;
        let mut previous = None;
        for c in text.chars() {
            let id = font.glyph_id(c);
            if let Some(p) = previous {
                pen += font.kern(p, id);
            }
            previous = Some(id);
            let glyph = id.with_scale_and_position(scale, point(pen, baseline));
            pen += font.h_advance(id);
            let Some(outline) = self.font.outline_glyph(glyph) else {
                continue;
            };
            let bounds = outline.px_bounds();
            let bitmap = &mut self.bitmap;
            outline.draw(|x, y, coverage| {
                if coverage <= 0.0 || result.is_err() {
                    return;
                }
                let lx = bounds.min.x as i32 + x as i32 + dx;
                let ly = bounds.min.y as i32 + y as i32 + dy;
                let (tx, ty) = transform.transform(lx, ly);
                let (px, py) = (pos.0 + tx, pos.1 + ty);
                if px >= 0 && py >= 0 && (px as u32) < canvas_w && (py as u32) < canvas_h {
                    let alpha = color.alpha * f64::from(coverage.min(1.0));
                    result = bitmap.draw_pixel((px, py), BackendColor { alpha, rgb: color.rgb });
                }
            });
            if result.is_err() {
                break;
            }
        }
        result
    }
}

/// Anti-aliased coverage of a stroked polyline over its bounding box.
struct Coverage {
    x0: i32,
    y0: i32,
    width: usize,
    cells: Vec<f32>,
}

impl Coverage {
    /// The pixels within `stroke / 2` of the polyline through the pixel centres `points`
    /// (plotters' integer coordinates), with a one-pixel linear falloff; overlapping segments
    /// take the largest coverage, so joints and self-overlaps are not darkened. `None` if
    /// nothing of it is on the `(width, height)` canvas or there is no segment.
    fn of_polyline(points: &[BackendCoord], stroke: f64, (w, h): (u32, u32)) -> Option<Self> {
        if points.len() < 2 || w == 0 || h == 0 {
            return None;
        }
        let reach = stroke / 2.0 + 0.5;
        let pad = reach.ceil() as i32;
        let (mut x0, mut y0, mut x1, mut y1) = (i32::MAX, i32::MAX, i32::MIN, i32::MIN);
        for &(x, y) in points {
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
        }
        let x0 = x0.saturating_sub(pad).max(0);
        let y0 = y0.saturating_sub(pad).max(0);
        let x1 = x1.saturating_add(pad).min(w as i32 - 1);
        let y1 = y1.saturating_add(pad).min(h as i32 - 1);
        if x0 > x1 || y0 > y1 {
            return None;
        }
        let width = (x1 - x0 + 1) as usize;
        let mut cells = vec![0.0_f32; width * (y1 - y0 + 1) as usize];
        for segment in points.windows(2) {
            let (ax, ay) = (f64::from(segment[0].0), f64::from(segment[0].1));
            let (bx, by) = (f64::from(segment[1].0), f64::from(segment[1].1));
            let (dx, dy) = (bx - ax, by - ay);
            let length2 = dx * dx + dy * dy;
            let row_lo = ((ay.min(by) - reach).floor() as i32).max(y0);
            let row_hi = ((ay.max(by) + reach).ceil() as i32).min(y1);
            for py in row_lo..=row_hi {
                let y = f64::from(py);
                // The part of the segment within `reach` of this row, widened by `reach`.
                let (t_lo, t_hi) = if dy == 0.0 {
                    (0.0, 1.0)
                } else {
                    let (t1, t2) = ((y - reach - ay) / dy, (y + reach - ay) / dy);
                    (t1.min(t2).clamp(0.0, 1.0), t1.max(t2).clamp(0.0, 1.0))
                };
                let (xa, xb) = (ax + t_lo * dx, ax + t_hi * dx);
                let col_lo = ((xa.min(xb) - reach).floor() as i32).max(x0);
                let col_hi = ((xa.max(xb) + reach).ceil() as i32).min(x1);
                let row = (py - y0) as usize * width;
                for px in col_lo..=col_hi {
                    let x = f64::from(px);
                    let t = if length2 > 0.0 {
                        (((x - ax) * dx + (y - ay) * dy) / length2).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    let (ex, ey) = (ax + t * dx - x, ay + t * dy - y);
                    let c = (reach - (ex * ex + ey * ey).sqrt()).clamp(0.0, 1.0) as f32;
                    let cell = &mut cells[row + (px - x0) as usize];
                    *cell = cell.max(c);
                }
            }
        }
        Some(Self { x0, y0, width, cells })
    }

    fn blend(
        &self,
        bitmap: &mut BitMapBackend<'_>,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>> {
        for (i, &c) in self.cells.iter().enumerate() {
            if c > 0.0 {
                let x = self.x0 + (i % self.width) as i32;
                let y = self.y0 + (i / self.width) as i32;
                bitmap.draw_pixel(
                    (x, y),
                    BackendColor { alpha: color.alpha * f64::from(c), rgb: color.rgb },
                )?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polyline_coverage_is_crisp_on_pixel_centres_and_bounded() {
        // A one-pixel horizontal line covers exactly its row.
        let c = Coverage::of_polyline(&[(2, 5), (8, 5)], 1.0, (20, 20)).unwrap();
        let at = |x: i32, y: i32| c.cells[(y - c.y0) as usize * c.width + (x - c.x0) as usize];
        assert_eq!(at(5, 5), 1.0);
        assert_eq!(at(5, 4), 0.0);
        assert_eq!(at(5, 6), 0.0);
        // A spike up and straight back down stays within half the stroke of its tip.
        let c = Coverage::of_polyline(&[(10, 50), (11, 2), (12, 50)], 2.0, (40, 80)).unwrap();
        assert!(c.y0 >= 0 && c.y0 <= 2);
        let last_row = c.y0 as usize + c.cells.len() / c.width - 1;
        assert!(last_row <= 52, "{last_row}");
        // Off the canvas: nothing.
        assert!(Coverage::of_polyline(&[(-50, -50), (-40, -40)], 2.0, (10, 10)).is_none());
    }
}
