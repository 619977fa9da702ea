//! The detector's inference pass on the CPU as one loop over each frame's pixels: the cell means
//! of the pixels' probabilities, from the per-instruction colour tables that
//! [`super::detector::Detector`] makes with libtorch.
//!
//! Why: the same arithmetic as libtorch ops is about twenty passes over [B, H, W] tensors of
//! 5 MB a batch each, and a third of the service's time went to the kernel faulting those
//! tensors in again (docs/annotator.md, session 26). Training keeps the libtorch ops, which it
//! needs for the gradients; `detector::tests` checks that both give the same q.

use wide::f32x8;

/// How a frame's bytes hold its pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Layout {
    /// [3, H, W]: a plane per channel.
    Planar,
    /// [H, W, 3]: the render's own order.
    Interleaved,
}

/// Each pixel's colour as an index into the batch's own colours [B·H·W], and those colours
/// (their index among the 2^(3·bits) quantised colours) in the order first seen, for `frames`
/// of `n` = H·W pixels a frame in `layout`. A batch shows a few thousand of the 262,144 colours
/// of 6 bits, so only those are scored.
pub(super) fn batch_colours(frames: &[u8], n: usize, bits: u32, layout: Layout) -> (Vec<u32>, Vec<i64>) {
    let drop = 8 - bits;
    let quantised = |r: u8, g: u8, b: u8| ((r >> drop) as usize) << (2 * bits) | ((g >> drop) as usize) << bits | (b >> drop) as usize;
    let mut slot = vec![u32::MAX; 1 << (3 * bits)];
    let (mut index, mut used) = (Vec::with_capacity(frames.len() / 3), Vec::new());
    let mut push = |colour: usize| {
        if slot[colour] == u32::MAX {
            slot[colour] = used.len() as u32;
            used.push(colour as i64);
        }
        index.push(slot[colour]);
    };
    for frame in frames.chunks_exact(3 * n) {
        match layout {
            Layout::Planar => {
                let (r, g, b) = (&frame[..n], &frame[n..2 * n], &frame[2 * n..]);
                for i in 0..n {
                    push(quantised(r[i], g[i], b[i]));
                }
            }
            Layout::Interleaved => {
                for p in frame.chunks_exact(3) {
                    push(quantised(p[0], p[1], p[2]));
                }
            }
        }
    }
    (index, used)
}

/// What one inference pass reads.
pub(super) struct Pass<'a> {
    /// Each pixel's colour among the batch's, [B·H·W] ([`batch_colours`]).
    pub index: &'a [u32],
    /// The batch's colours.
    pub colours: usize,
    /// Each distinct instruction's own score per colour of the batch, [U, colours], the offset added.
    pub score: &'a [f32],
    /// With a context window: each distinct instruction's context score per colour, [U, colours],
    /// the window's side and 1 / the frame pixels inside it around each pixel, [H, W].
    pub context: Option<(&'a [f32], usize, &'a [f32])>,
    /// The distinct instruction of each frame, [B].
    pub which: &'a [i64],
    /// Without the gate: the U-Net's logits, added to the pixels of their cell, [B, S, S].
    pub prior: Option<&'a [f32]>,
    pub power: f64,
    /// Map cell of each frame row [H] and column [W], and the pixels of each cell [S, S].
    pub cell_y: &'a [usize],
    pub cell_x: &'a [usize],
    pub cell_pixels: &'a [f32],
    pub side: usize,
}

/// The mean of each map cell's pixel probabilities (to the power), [B, S, S], for B frames of
/// H×W pixels. A row at a time: its logits gathered, their probabilities in SIMD lanes, added
/// into the band of rows of one cell row, which goes into its cells once the band is done.
pub(super) fn cell_means((b, h, w): (usize, usize, usize), pass: &Pass) -> Vec<f32> {
    let (n, s, colours) = (h * w, pass.side, pass.colours);
    let mut out = vec![0f32; b * s * s];
    // Scratch for the context window: each pixel's context score, its row sums, its window mean.
    let (mut ctx, mut rows, mut means) = (vec![0f32; n], vec![0f32; n], vec![0f32; n]);
    let (mut row, mut band) = (vec![0f32; w], vec![0f32; w]);
    for f in 0..b {
        let index = &pass.index[f * n..(f + 1) * n];
        let table = pass.which[f] as usize * colours;
        let score = &pass.score[table..table + colours];
        if let Some((context, k, inv_count)) = pass.context {
            let context = &context[table..table + colours];
            for (c, &i) in ctx.iter_mut().zip(index) {
                *c = context[i as usize];
            }
            box_mean(&ctx, &mut rows, &mut means, (h, w), k, inv_count);
        }
        let cells = &mut out[f * s * s..(f + 1) * s * s];
        band.fill(0.0);
        for y in 0..h {
            let cell_row = pass.cell_y[y] * s;
            let at = y * w;
            for (l, &i) in row.iter_mut().zip(&index[at..at + w]) {
                *l = score[i as usize];
            }
            if pass.context.is_some() {
                for (l, &m) in row.iter_mut().zip(&means[at..at + w]) {
                    *l += m;
                }
            }
            if let Some(prior) = pass.prior {
                let prior = &prior[f * s * s + cell_row..][..s];
                for (l, &c) in row.iter_mut().zip(pass.cell_x) {
                    *l += prior[c];
                }
            }
            probabilities(&mut row, pass.power);
            for (a, &p) in band.iter_mut().zip(&row) {
                *a += p;
            }
            if y + 1 == h || pass.cell_y[y + 1] != pass.cell_y[y] {
                let cells = &mut cells[cell_row..cell_row + s];
                for (a, &c) in band.iter_mut().zip(pass.cell_x) {
                    cells[c] += *a;
                    *a = 0.0;
                }
            }
        }
        for (c, &count) in cells.iter_mut().zip(pass.cell_pixels) {
            *c /= count;
        }
    }
    out
}

/// Logits → their sigmoids to the power `p`, eight lanes at a time (libm's scalar `expf` and
/// the division were most of this pass).
fn probabilities(row: &mut [f32], p: f64) {
    let mut lanes = row.chunks_exact_mut(8);
    for l in &mut lanes {
        let x = f32x8::from(<[f32; 8]>::try_from(&*l).expect("8 lanes"));
        // Not `recip`: on SSE that is the 12-bit estimate.
        let sigmoid = f32x8::ONE / (f32x8::ONE + (-x).exp());
        let q = match p {
            1.0 => sigmoid,
            2.0 => sigmoid * sigmoid,
            3.0 => sigmoid * sigmoid * sigmoid,
            4.0 => (sigmoid * sigmoid) * (sigmoid * sigmoid),
            _ => sigmoid.powf_simd(f32x8::splat(p as f32)),
        };
        l.copy_from_slice(&q.to_array());
    }
    for l in lanes.into_remainder() {
        *l = (1.0 / (1.0 + (-*l).exp())).powf(p as f32);
    }
}

/// The mean of `x` [H, W] over the k×k window around each pixel, the frame's edge counting only
/// the pixels inside it, into `out` (a row pass into `rows`, then a column pass).
fn box_mean(x: &[f32], rows: &mut [f32], out: &mut [f32], (h, w): (usize, usize), k: usize, inv_count: &[f32]) {
    let r = k / 2;
    // Shifted adds over the row, in the order of the window's pixels, so that the loops vectorise.
    for y in 0..h {
        let (src, dst) = (&x[y * w..(y + 1) * w], &mut rows[y * w..(y + 1) * w]);
        dst.fill(0.0);
        for d in 0..=2 * r {
            // dst[x] += src[x + d − r] where that pixel lies inside the row.
            let (lo, hi) = (r.saturating_sub(d), (w + r).saturating_sub(d).min(w));
            if lo < hi {
                for (o, &v) in dst[lo..hi].iter_mut().zip(&src[lo + d - r..hi + d - r]) {
                    *o += v;
                }
            }
        }
    }
    for y in 0..h {
        let dst = &mut out[y * w..(y + 1) * w];
        dst.fill(0.0);
        for yy in y.saturating_sub(r)..(y + r + 1).min(h) {
            for (d, &v) in dst.iter_mut().zip(&rows[yy * w..(yy + 1) * w]) {
                *d += v;
            }
        }
        for (d, &c) in dst.iter_mut().zip(&inv_count[y * w..(y + 1) * w]) {
            *d *= c;
        }
    }
}
