//! Text set glyph by glyph at the positions the font gives, for every picture.
//!
//! plotters' own `ab_glyph` text (0.3.7) draws each glyph's outline from the left
//! edge of its pixel box at a caret truncated to whole pixels: it drops the
//! glyph's left side bearing and rounds every advance down, so letters with a wide
//! bearing crowd their left neighbour and the spaces between words shrink
//! ("inform ation", "redlines"). [`Typeset`] wraps a backend and replaces its
//! `draw_text` and `estimate_text_size` with a layout that places every glyph at
//! its fractional caret position, outline bearing included, with kerning, on one
//! baseline (the font's ascent below the top of the text box), so everything
//! plotters draws — captions, tick labels, axis descriptions (rotated too), legends
//! — is spaced as the font intends.

use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use plotters::prelude::DrawingBackend;
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind,
};

use super::DEJAVU_SANS;

/// The shipped font, parsed once.
fn font() -> Option<&'static FontRef<'static>> {
    static FONT: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    FONT.get_or_init(|| FontRef::try_from_slice(DEJAVU_SANS).ok())
        .as_ref()
}

/// One glyph's coverage, pixel by pixel, in the text box's frame (x right, y down,
/// origin at the box's top left corner).
struct Coverage {
    x: i32,
    y: i32,
    alpha: f32,
}

/// The size of the box `text` occupies at `size` pixels: the advance width and
/// the font's ascent − descent, whole pixels.
pub fn text_box(text: &str, size: f64) -> (u32, u32) {
    let Some(font) = font() else {
        return (0, 0);
    };
    let scaled = font.as_scaled(PxScale::from(size as f32));
    let mut caret = 0.0f32;
    let mut previous = None;
    for c in text.chars() {
        let id = scaled.glyph_id(c);
        if let Some(p) = previous {
            caret += scaled.kern(p, id);
        }
        caret += scaled.h_advance(id);
        previous = Some(id);
    }
    (
        caret.ceil().max(0.0) as u32,
        (scaled.ascent() - scaled.descent()).ceil() as u32,
    )
}

/// Every covered pixel of `text` at `size`, in the text box's frame.
fn rasterize(text: &str, size: f64, mut f: impl FnMut(Coverage)) {
    let Some(font) = font() else {
        return;
    };
    let scale = PxScale::from(size as f32);
    let scaled = font.as_scaled(scale);
    let baseline = scaled.ascent();
    let mut caret = 0.0f32;
    let mut previous = None;
    for c in text.chars() {
        let id = scaled.glyph_id(c);
        if let Some(p) = previous {
            caret += scaled.kern(p, id);
        }
        previous = Some(id);
        let glyph = id.with_scale_and_position(scale, point(caret, baseline));
        caret += scaled.h_advance(id);
        let Some(outline) = font.outline_glyph(glyph) else {
            continue; // a space
        };
        let bounds = outline.px_bounds();
        let (x0, y0) = (bounds.min.x as i32, bounds.min.y as i32);
        outline.draw(|x, y, alpha| {
            if alpha > 0.0 {
                f(Coverage {
                    x: x0 + x as i32,
                    y: y0 + y as i32,
                    alpha,
                });
            }
        });
    }
}

/// A backend whose text is set by [`rasterize`] (see the module docs); every other
/// drawing call goes to the wrapped backend unchanged.
pub struct Typeset<B>(pub B);

impl<B: DrawingBackend> DrawingBackend for Typeset<B> {
    type ErrorType = B::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.0.get_size()
    }

    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.ensure_prepared()
    }

    fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.present()
    }

    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_pixel(point, color)
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_line(from, to, style)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_path(path, style)
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.fill_polygon(vert, style)
    }

    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.0.blit_bitmap(pos, size, src)
    }

    fn estimate_text_size<TStyle: BackendTextStyle>(
        &self,
        text: &str,
        style: &TStyle,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        Ok(text_box(text, style.size()))
    }

    fn draw_text<TStyle: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &TStyle,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let (width, height) = text_box(text, style.size());
        let (width, height) = (width as i32, height as i32);
        let anchor = style.anchor();
        let dx = match anchor.h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match anchor.v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let transform = style.transform();
        let (w, h) = self.get_size();
        let mut pixels = Vec::new();
        rasterize(text, style.size(), |c| pixels.push(c));
        for c in pixels {
            let (x, y) = transform.transform(c.x + dx, c.y + dy);
            let (x, y) = (pos.0 + x, pos.1 + y);
            if x >= 0 && y >= 0 && x < w as i32 && y < h as i32 {
                self.0.draw_pixel(
                    (x, y),
                    BackendColor {
                        alpha: color.alpha * f64::from(c.alpha.min(1.0)),
                        rgb: color.rgb,
                    },
                )?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use plotters::prelude::*;

    /// `text` drawn by plotters on a [`Typeset`] bitmap, as inked columns.
    fn drawn_columns(text: &str, size: f64) -> Vec<bool> {
        crate::plot::register_shipped_font().unwrap();
        let (w, h) = (600u32, 120u32);
        let mut buf = vec![255u8; (w * h * 3) as usize];
        {
            let root = Typeset(BitMapBackend::with_buffer(&mut buf, (w, h))).into_drawing_area();
            let font = (crate::plot::FONT, size).into_font();
            root.draw(&Text::new(text, (10, 10), font)).unwrap();
            root.present().unwrap();
        }
        (0..w as usize)
            .map(|x| (0..h as usize).any(|y| buf[(y * w as usize + x) * 3] < 128))
            .collect()
    }

    /// The blank columns between the first and the second run of ink.
    fn first_gap(ink: &[bool]) -> usize {
        let start = ink.iter().position(|&i| i).unwrap();
        let end_of_first = start + ink[start..].iter().position(|&i| !i).unwrap();
        ink[end_of_first..].iter().position(|&i| i).unwrap()
    }

    #[test]
    fn the_gap_between_two_letters_is_the_fonts() {
        // At 60 px the left bearing of "i" is about 5 px: a layout that drops it
        // (plotters 0.3.7) or truncates the caret misses the font's gap by more
        // than the rasterizer's pixel of rounding.
        let font = font().unwrap();
        let size = 60.0f32;
        let scaled = font.as_scaled(PxScale::from(size));
        let k = scaled.h_scale_factor();
        for pair in ["ni", "li", "mi", "io", "nl"] {
            let mut c = pair.chars();
            let (a, b) = (c.next().unwrap(), c.next().unwrap());
            let (ia, ib) = (font.glyph_id(a), font.glyph_id(b));
            let (oa, ob) = (font.outline(ia).unwrap(), font.outline(ib).unwrap());
            let expected = scaled.h_advance(ia) + scaled.kern(ia, ib) + k * ob.bounds.min.x
                - k * oa.bounds.max.x;
            let drawn = first_gap(&drawn_columns(pair, f64::from(size))) as f32;
            assert!(
                (drawn - expected).abs() <= 1.5,
                "{pair}: {drawn} blank columns between the letters, the font says {expected:.2}"
            );
        }
    }

    #[test]
    fn a_space_is_as_wide_as_the_font_says() {
        let font = font().unwrap();
        let scaled = font.as_scaled(PxScale::from(16.0));
        let (with_space, _) = text_box("a b", 16.0);
        let (without, _) = text_box("ab", 16.0);
        let space = scaled.h_advance(font.glyph_id(' '));
        assert!((with_space as f32 - without as f32 - space).abs() <= 1.0);
    }

    #[test]
    fn text_sits_inside_its_box() {
        let (w, h) = text_box("Ågy (m²)", 20.0);
        let mut outside = 0;
        rasterize("Ågy (m²)", 20.0, |c| {
            if c.x < 0 || c.y < 0 || c.x > w as i32 || c.y > h as i32 {
                outside += 1;
            }
        });
        assert_eq!(outside, 0);
    }
}
