//! Preprocessing exactly as Ultralytics does it: letterbox to the model size (aspect kept,
//! gray 114 padding split evenly), OpenCV-style bilinear resize, RGB, `/255`, CHW float.
//! [`Letterbox::rect`] is Ultralytics' `LetterBox(auto=True)` (what `predict` does with a
//! dynamic model): the smallest stride-multiple rectangle holding the scaled image, 640x384
//! for a 1280x720 frame. [`Scratch`] keeps the resize buffers between frames.
//!
//! The resize reproduces `cv2.resize(..., INTER_LINEAR)` on 8-bit images: half-pixel centres,
//! no antialiasing, 11-bit fixed-point weights and the rounding of OpenCV's vector path, and
//! OpenCV's switch to area averaging for an exact 2x reduction in both directions. The
//! rounding rules (Python's round-half-to-even, the `- 0.1` in the padding) follow
//! `ultralytics.data.augment.LetterBox` and `ultralytics.utils.ops.scale_boxes`.

/// The gray value Ultralytics pads with.
pub const PAD_VALUE: u8 = 114;

/// Fixed-point scale of OpenCV's resize weights (`INTER_RESIZE_COEF_SCALE`).
const COEF_SCALE: f32 = 2048.0;

/// How a source image maps into the model input, and back.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Letterbox {
    pub src_w: u32,
    pub src_h: u32,
    pub dst_w: u32,
    pub dst_h: u32,
    /// Scale from source to model pixels.
    pub gain: f64,
    /// Size of the resized image inside the padding.
    pub resized_w: u32,
    pub resized_h: u32,
    /// Padding on the left and on the top, in model pixels.
    pub pad_left: u32,
    pub pad_top: u32,
    /// The padding `scale_boxes` subtracts when mapping back (almost always equal to the above).
    undo_left: f64,
    undo_top: f64,
}

impl Letterbox {
    /// The letterbox of a `src_w` x `src_h` image into a `dst_w` x `dst_h` model input.
    pub fn new(src_w: u32, src_h: u32, dst_w: u32, dst_h: u32) -> Self {
        let gain = f64::min(dst_h as f64 / src_h as f64, dst_w as f64 / src_w as f64);
        let resized_w = ((src_w as f64 * gain).round_ties_even() as u32).clamp(1, dst_w);
        let resized_h = ((src_h as f64 * gain).round_ties_even() as u32).clamp(1, dst_h);
        Self::with_resized(src_w, src_h, dst_w, dst_h, resized_w, resized_h)
    }

    /// Ultralytics' minimal-padding letterbox (`LetterBox(new_shape, auto=True, stride)`): the
    /// image is scaled to fit `bound_w` x `bound_h` as by [`Letterbox::new`], then padded only
    /// up to the next multiple of `stride` on each axis, the padding split on both sides.
    /// 1280x720 into 640x640 at stride 32 gives a 640x384 input (12 rows above, 12 below).
    pub fn rect(src_w: u32, src_h: u32, bound_w: u32, bound_h: u32, stride: u32) -> Self {
        let r = f64::min(bound_h as f64 / src_h as f64, bound_w as f64 / src_w as f64);
        let resized_w = ((src_w as f64 * r).round_ties_even() as u32).clamp(1, bound_w);
        let resized_h = ((src_h as f64 * r).round_ties_even() as u32).clamp(1, bound_h);
        let stride = stride.max(1);
        let dst_w = resized_w + (bound_w - resized_w) % stride;
        let dst_h = resized_h + (bound_h - resized_h) % stride;
        Self::with_resized(src_w, src_h, dst_w, dst_h, resized_w, resized_h)
    }

    /// The mapping for an image resized to `resized_w` x `resized_h` and padded to `dst_w` x
    /// `dst_h`. The way back is `scale_boxes`': its gain and padding come from the two shapes.
    fn with_resized(src_w: u32, src_h: u32, dst_w: u32, dst_h: u32, resized_w: u32, resized_h: u32) -> Self {
        let gain = f64::min(dst_h as f64 / src_h as f64, dst_w as f64 / src_w as f64);
        let dw = (dst_w - resized_w) as f64 / 2.0;
        let dh = (dst_h - resized_h) as f64 / 2.0;
        let undo = |dst: u32, src: u32| ((dst as f64 - src as f64 * gain) / 2.0 - 0.1).round_ties_even();
        Letterbox {
            src_w,
            src_h,
            dst_w,
            dst_h,
            gain,
            resized_w,
            resized_h,
            pad_left: (dw - 0.1).round_ties_even() as u32,
            pad_top: (dh - 0.1).round_ties_even() as u32,
            undo_left: undo(dst_w, src_w),
            undo_top: undo(dst_h, src_h),
        }
    }

    /// Maps a point from model-input pixels back to source pixels (not clipped).
    pub fn to_source(&self, x: f32, y: f32) -> (f32, f32) {
        (((x as f64 - self.undo_left) / self.gain) as f32, ((y as f64 - self.undo_top) / self.gain) as f32)
    }

    /// Values in the CHW tensor of this letterbox (`3 x dst_h x dst_w`).
    pub fn tensor_len(&self) -> usize {
        3 * self.dst_w as usize * self.dst_h as usize
    }

    /// Fills `tensor` (3 x dst_h x dst_w, CHW, RGB, 0..1) from a packed RGB8 image.
    /// `scratch` is reused between calls (the resize's taps and rows). The resize hands over
    /// one row at a time, written straight into the three planes: no resized image in between.
    pub fn apply(&self, rgb: &[u8], tensor: &mut [f32], scratch: &mut Scratch) {
        let (sw, sh) = (self.src_w as usize, self.src_h as usize);
        let (dw, dh) = (self.dst_w as usize, self.dst_h as usize);
        let (rw, rh) = (self.resized_w as usize, self.resized_h as usize);
        assert_eq!(rgb.len(), sw * sh * 3, "image buffer does not match the letterbox size");
        assert_eq!(tensor.len(), 3 * dw * dh, "tensor does not match the model input size");
        let pad = UNIT[PAD_VALUE as usize];
        let plane = dw * dh;
        let (left, top) = (self.pad_left as usize, self.pad_top as usize);
        let (red, rest) = tensor.split_at_mut(plane);
        let (green, blue) = rest.split_at_mut(plane);
        for y in (0..top).chain(top + rh..dh) {
            for p in [&mut *red, &mut *green, &mut *blue] {
                p[y * dw..(y + 1) * dw].fill(pad);
            }
        }
        let mut put = |y: usize, pixels: &[u8]| {
            let at = (top + y) * dw;
            for p in [&mut *red, &mut *green, &mut *blue] {
                p[at..at + left].fill(pad);
                p[at + left + rw..at + dw].fill(pad);
            }
            let span = at + left..at + left + rw;
            let planes = red[span.clone()].iter_mut().zip(&mut green[span.clone()]).zip(&mut blue[span]);
            for (px, ((r, g), b)) in pixels.chunks_exact(3).zip(planes) {
                (*r, *g, *b) = (UNIT[px[0] as usize], UNIT[px[1] as usize], UNIT[px[2] as usize]);
            }
        };
        if (rw, rh) == (sw, sh) {
            for (y, pixels) in rgb.chunks_exact(sw * 3).enumerate() {
                put(y, pixels);
            }
        } else {
            scratch.resizer.resize_rows(rgb, sw, sh, rw, rh, put);
        }
    }
}

/// `v / 255` for every 8-bit value, as Ultralytics' `im / 255` gives it in float32.
const UNIT: [f32; 256] = {
    let mut table = [0.0; 256];
    let mut v = 0;
    while v < 256 {
        table[v] = v as f32 / 255.0;
        v += 1;
    }
    table
};

/// Buffers of [`Letterbox::apply`] kept between frames: no allocation once the sizes repeat.
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    resizer: Resizer,
}

/// One output coordinate's source index and fixed-point weights.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Tap {
    index: usize,
    w0: i32,
    w1: i32,
}

/// OpenCV's linear-interpolation taps along one axis (clamped at the borders).
fn linear_taps(src_len: usize, dst_len: usize) -> Vec<Tap> {
    let scale = src_len as f64 / dst_len as f64;
    (0..dst_len)
        .map(|d| {
            let f = ((d as f64 + 0.5) * scale - 0.5) as f32;
            let mut s = f.floor() as i64;
            let mut frac = f - s as f32;
            if s < 0 {
                s = 0;
                frac = 0.0;
            }
            if s >= src_len as i64 - 1 {
                s = src_len as i64 - 1;
                frac = 0.0;
            }
            Tap {
                index: s as usize,
                w0: ((1.0 - frac) * COEF_SCALE).round_ties_even() as i32,
                w1: (frac * COEF_SCALE).round_ties_even() as i32,
            }
        })
        .collect()
}

/// `cv2.resize(src, (dst_w, dst_h), interpolation=cv2.INTER_LINEAR)` for packed RGB8.
pub fn resize_linear_rgb8(src: &[u8], sw: usize, sh: usize, dst: &mut [u8], dw: usize, dh: usize) {
    Resizer::default().resize(src, sw, sh, dst, dw, dh)
}

/// [`resize_linear_rgb8`] with its taps (per size) and row buffers kept between calls.
#[derive(Clone, Debug, Default)]
pub struct Resizer {
    /// `(sw, sh, dw, dh)` the taps were made for.
    sizes: (usize, usize, usize, usize),
    xt: Vec<Tap>,
    yt: Vec<Tap>,
    /// The horizontal pass of two source rows, with the row each holds.
    rows: [(usize, Vec<i32>); 2],
    /// The output row being handed over.
    line: Vec<u8>,
    /// A 2x reduction's two source rows, summed.
    sums: Vec<u16>,
}

impl Resizer {
    /// Resizes `src` (`sw` x `sh`) into `dst` (`dw` x `dh`), as [`resize_linear_rgb8`].
    pub fn resize(&mut self, src: &[u8], sw: usize, sh: usize, dst: &mut [u8], dw: usize, dh: usize) {
        assert_eq!(dst.len(), dw * dh * 3);
        self.resize_rows(src, sw, sh, dw, dh, |y, row| dst[y * dw * 3..(y + 1) * dw * 3].copy_from_slice(row));
    }

    /// Resizes `src` (`sw` x `sh`) to `dw` x `dh` as [`Resizer::resize`], handing each output
    /// row (packed RGB8) to `row` with its index, in order, instead of storing the image.
    pub fn resize_rows(
        &mut self,
        src: &[u8],
        sw: usize,
        sh: usize,
        dw: usize,
        dh: usize,
        mut row: impl FnMut(usize, &[u8]),
    ) {
        assert_eq!(src.len(), sw * sh * 3);
        self.line.resize(dw * 3, 0);
        if sw == dw * 2 && sh == dh * 2 {
            for y in 0..dh {
                halve_area_row(&src[2 * y * sw * 3..(2 * y + 2) * sw * 3], sw, &mut self.sums, &mut self.line);
                row(y, &self.line);
            }
            return;
        }
        if self.sizes != (sw, sh, dw, dh) || self.xt.is_empty() {
            self.sizes = (sw, sh, dw, dh);
            self.xt = linear_taps(sw, dw);
            self.yt = linear_taps(sh, dh);
        }
        let Resizer { xt, yt, rows, line, .. } = self;
        for row in rows.iter_mut() {
            row.0 = usize::MAX;
            row.1.resize(dw * 3, 0);
        }
        // Horizontal pass of the two source rows each output row needs, cached by source row.
        let hpass = |y: usize, out: &mut Vec<i32>| {
            let line = &src[y * sw * 3..(y + 1) * sw * 3];
            for (x, t) in xt.iter().enumerate() {
                let next = (t.index + 1).min(sw - 1);
                for c in 0..3 {
                    out[x * 3 + c] = line[t.index * 3 + c] as i32 * t.w0 + line[next * 3 + c] as i32 * t.w1;
                }
            }
        };
        for (y, t) in yt.iter().enumerate() {
            let y0 = t.index;
            let y1 = (t.index + 1).min(sh - 1);
            if rows[0].0 != y0 {
                if rows[1].0 == y0 {
                    rows.swap(0, 1);
                } else {
                    rows[0].0 = y0;
                    hpass(y0, &mut rows[0].1);
                }
            }
            if rows[1].0 != y1 {
                rows[1].0 = y1;
                hpass(y1, &mut rows[1].1);
            }
            let (b0, b1) = (t.w0, t.w1);
            for (i, o) in line.iter_mut().enumerate() {
                // OpenCV's vector path: ((s0 >> 4) * b0 >> 16) + ((s1 >> 4) * b1 >> 16), then (+2) >> 2.
                let v = (((rows[0].1[i] >> 4) * b0) >> 16) + (((rows[1].1[i] >> 4) * b1) >> 16);
                *o = ((v + 2) >> 2).clamp(0, 255) as u8;
            }
            row(y, line);
        }
    }
}

/// One output row of an exact 2x reduction (OpenCV's INTER_AREA fast path): each pixel the
/// rounded mean of a 2x2 block of `rows`, two source rows `sw` pixels wide. The two rows are
/// summed first (`sums`, kept between calls), which vectorises, then pairs of pixels.
fn halve_area_row(rows: &[u8], sw: usize, sums: &mut Vec<u16>, out: &mut [u8]) {
    let (r0, r1) = rows.split_at(sw * 3);
    sums.clear();
    sums.extend(r0.iter().zip(r1).map(|(&a, &b)| a as u16 + b as u16));
    for (o, s) in out.chunks_exact_mut(3).zip(sums.chunks_exact(6)) {
        for c in 0..3 {
            o[c] = ((s[c] + s[c + 3] + 2) >> 2) as u8;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bus_photo_letterbox_by_hand() {
        // 810 x 1080 into 640 x 640: gain 640/1080, resized 480 x 640, 80 px each side.
        let lb = Letterbox::new(810, 1080, 640, 640);
        assert_eq!((lb.resized_w, lb.resized_h), (480, 640));
        assert_eq!((lb.pad_left, lb.pad_top), (80, 0));
        let (x, y) = lb.to_source(80.0 + 240.0, 320.0);
        assert!((x - 405.0).abs() < 1e-3 && (y - 540.0).abs() < 1e-3);
    }

    #[test]
    fn zidane_photo_letterbox_by_hand() {
        // 1280 x 720 into 640 x 640: gain 0.5, resized 640 x 360, 140 px top and bottom.
        let lb = Letterbox::new(1280, 720, 640, 640);
        assert_eq!((lb.resized_w, lb.resized_h, lb.pad_left, lb.pad_top), (640, 360, 0, 140));
    }

    #[test]
    fn rect_letterbox_pads_to_the_next_stride_only() {
        // 1280 x 720, bound 640 x 640: resized 640 x 360, padded to 384 (12 rows each side).
        let lb = Letterbox::rect(1280, 720, 640, 640, 32);
        assert_eq!((lb.dst_w, lb.dst_h, lb.resized_w, lb.resized_h), (640, 384, 640, 360));
        assert_eq!((lb.pad_left, lb.pad_top), (0, 12));
        assert_eq!(lb.tensor_len(), 3 * 640 * 384);
        let (x, y) = lb.to_source(320.0, 12.0 + 180.0);
        assert!((x - 640.0).abs() < 1e-3 && (y - 360.0).abs() < 1e-3);
        // bus.jpg, 810 x 1080: resized 480 x 640, already a multiple of 32: no padding at all.
        let lb = Letterbox::rect(810, 1080, 640, 640, 32);
        assert_eq!((lb.dst_w, lb.dst_h, lb.pad_left, lb.pad_top), (480, 640, 0, 0));
        // 1000 x 500: resized 640 x 320, a multiple of 32 too.
        let lb = Letterbox::rect(1000, 500, 640, 640, 32);
        assert_eq!((lb.dst_w, lb.dst_h), (640, 320));
        // 640 x 481: padded by (640 - 481) mod 32 = 31 rows to 512: 15 above (round(15.5 - 0.1)), 16 below.
        let lb = Letterbox::rect(640, 481, 640, 640, 32);
        assert_eq!((lb.dst_w, lb.dst_h, lb.pad_top), (640, 512, 15));
        // A bound that is not square: 1280 x 720 into 640 x 384 is that same rectangle.
        assert_eq!(Letterbox::rect(1280, 720, 640, 384, 32), Letterbox::rect(1280, 720, 640, 640, 32));
        // With a square bound a square image fills it; the plain letterbox is the same there.
        assert_eq!(Letterbox::rect(1000, 1000, 640, 640, 32), Letterbox::new(1000, 1000, 640, 640));
    }

    #[test]
    fn a_reused_resizer_gives_what_a_fresh_one_gives() {
        let src: Vec<u8> = (0..37 * 23 * 3).map(|i| (i * 7 % 251) as u8).collect();
        let mut reused = Resizer::default();
        for (dw, dh) in [(20, 11), (50, 30), (20, 11), (37, 23)] {
            let (mut a, mut b) = (vec![0u8; dw * dh * 3], vec![0u8; dw * dh * 3]);
            reused.resize(&src, 37, 23, &mut a, dw, dh);
            resize_linear_rgb8(&src, 37, 23, &mut b, dw, dh);
            assert_eq!(a, b, "{dw}x{dh}");
        }
    }

    #[test]
    fn odd_padding_puts_the_extra_pixel_at_the_end() {
        // 641 x 100 into 640 x 640: resized 640 x 100 (round(99.84)), 540 px of padding, 270 top.
        let lb = Letterbox::new(641, 100, 640, 640);
        assert_eq!((lb.resized_w, lb.resized_h), (640, 100));
        assert_eq!(lb.pad_top, 270);
        // 3 rows of padding, odd: round(1.5 - 0.1) = 1 on top, 2 at the bottom.
        let lb = Letterbox::new(64, 61, 64, 64);
        assert_eq!((lb.resized_h, lb.pad_top), (61, 1));
    }

    #[test]
    fn taps_match_opencv_for_a_3_to_2_reduction() {
        // scale 1.5: x0 -> 0.25, x1 -> 1.75 in source coordinates.
        let t = linear_taps(3, 2);
        assert_eq!(t[0], Tap { index: 0, w0: 1536, w1: 512 });
        assert_eq!(t[1], Tap { index: 1, w0: 512, w1: 1536 });
    }

    #[test]
    fn linear_resize_of_a_ramp() {
        // 1 row, values 0, 100, 200 (each channel) to 2 pixels: 25 and 175.
        let src: Vec<u8> = [0u8, 100, 200].iter().flat_map(|&v| [v, v, v]).collect();
        let mut dst = vec![0u8; 6];
        resize_linear_rgb8(&src, 3, 1, &mut dst, 2, 1);
        assert_eq!(dst, vec![25, 25, 25, 175, 175, 175]);
    }

    #[test]
    fn exact_halving_averages_blocks_with_rounding() {
        let src: Vec<u8> = [10u8, 11, 12, 13].iter().flat_map(|&v| [v, 0, 255]).collect();
        let mut dst = vec![0u8; 3];
        resize_linear_rgb8(&src, 2, 2, &mut dst, 1, 1);
        // (10 + 11 + 12 + 13 + 2) / 4 = 12
        assert_eq!(dst, vec![12, 0, 255]);
    }

    #[test]
    fn the_row_by_row_tensor_is_the_resized_image_in_planes() {
        // Truth the long way: the whole resized image first, then each value by the CHW
        // definition, divided by 255 at run time. Halving, linear up and down, identity, and
        // left/right padding; one Scratch reused across all of them.
        let mut scratch = Scratch::default();
        for (sw, sh, dw, dh) in
            [(64, 36, 32, 32), (40, 30, 32, 32), (33, 17, 64, 64), (20, 50, 32, 64), (16, 16, 16, 16)]
        {
            let src: Vec<u8> = (0..sw * sh * 3).map(|i| (i * 31 % 253) as u8).collect();
            let lb = Letterbox::new(sw as u32, sh as u32, dw, dh);
            let (rw, rh) = (lb.resized_w as usize, lb.resized_h as usize);
            let mut resized = vec![0u8; rw * rh * 3];
            resize_linear_rgb8(&src, sw, sh, &mut resized, rw, rh);
            let mut tensor = vec![f32::NAN; lb.tensor_len()];
            lb.apply(&src, &mut tensor, &mut scratch);
            let (dw, dh, left, top) = (dw as usize, dh as usize, lb.pad_left as usize, lb.pad_top as usize);
            for c in 0..3 {
                for y in 0..dh {
                    for x in 0..dw {
                        let inside = (left..left + rw).contains(&x) && (top..top + rh).contains(&y);
                        let v = if inside { resized[((y - top) * rw + x - left) * 3 + c] } else { PAD_VALUE };
                        assert_eq!(
                            tensor[(c * dh + y) * dw + x],
                            v as f32 / 255.0,
                            "{sw}x{sh} -> {dw}x{dh} c{c} ({x}, {y})"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn tensor_is_chw_rgb_with_gray_padding() {
        // A 2 x 1 red/blue image into a 4 x 4 input: 2 x 1 resized to 4 x 2, one padded row each side.
        let rgb = [255u8, 0, 0, 0, 0, 255];
        let lb = Letterbox::new(2, 1, 4, 4);
        assert_eq!((lb.resized_w, lb.resized_h, lb.pad_top), (4, 2, 1));
        let mut tensor = vec![0f32; 3 * 16];
        lb.apply(&rgb, &mut tensor, &mut Scratch::default());
        let pad = 114.0 / 255.0;
        assert_eq!(tensor[0], pad); // red plane, top row
        assert_eq!(tensor[4], 1.0); // red plane, row 1, leftmost: pure red
        assert_eq!(tensor[2 * 16 + 4 + 3], 1.0); // blue plane, row 1, rightmost: pure blue
        assert_eq!(tensor[2 * 16 + 15], pad); // blue plane, bottom row
    }
}
