//! The detector's inference pass on the CPU as one loop over each frame's pixels: the cell means
//! of the pixels' probabilities, from the per-instruction colour tables that
//! [`super::detector::Detector`] makes with libtorch.
//!
//! Why: the same arithmetic as libtorch ops is about twenty passes over [B, H, W] tensors of
//! 5 MB a batch each, and a third of the service's time went to the kernel faulting those
//! tensors in again (docs/annotator.md, session 26). Training keeps the libtorch ops, which it
//! needs for the gradients; `detector::tests` checks that both give the same q.

/// Each pixel's colour as an index into the batch's own colours [B·H·W], and those colours
/// (their index among the 2^(3·bits) quantised colours) in the order first seen, for `frames`
/// [B, 3, H, W] u8 of `n` = H·W pixels a frame. A batch shows a few thousand of the 262,144
/// colours of 6 bits, so only those are scored.
pub(super) fn batch_colours(frames: &[u8], n: usize, bits: u32) -> (Vec<u32>, Vec<i64>) {
    let drop = 8 - bits;
    let mut slot = vec![u32::MAX; 1 << (3 * bits)];
    let (mut index, mut used) = (Vec::with_capacity(frames.len() / 3), Vec::new());
    for frame in frames.chunks_exact(3 * n) {
        let (r, g, bl) = (&frame[..n], &frame[n..2 * n], &frame[2 * n..]);
        for i in 0..n {
            let colour = ((r[i] >> drop) as usize) << (2 * bits) | ((g[i] >> drop) as usize) << bits | (bl[i] >> drop) as usize;
            if slot[colour] == u32::MAX {
                slot[colour] = used.len() as u32;
                used.push(colour as i64);
            }
            index.push(slot[colour]);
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
/// H×W pixels.
pub(super) fn cell_means((b, h, w): (usize, usize, usize), pass: &Pass) -> Vec<f32> {
    let (n, s, colours) = (h * w, pass.side, pass.colours);
    let mut out = vec![0f32; b * s * s];
    // Scratch for the context window: each pixel's context score, its row sums, its window mean.
    let (mut ctx, mut rows, mut means) = (vec![0f32; n], vec![0f32; n], vec![0f32; n]);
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
        for y in 0..h {
            let cell_row = pass.cell_y[y] * s;
            for x in 0..w {
                let p = y * w + x;
                let cell = cell_row + pass.cell_x[x];
                let mut logit = score[index[p] as usize];
                if pass.context.is_some() {
                    logit += means[p];
                }
                if let Some(prior) = pass.prior {
                    logit += prior[f * s * s + cell];
                }
                cells[cell] += power(1.0 / (1.0 + (-logit).exp()), pass.power);
            }
        }
        for (c, &count) in cells.iter_mut().zip(pass.cell_pixels) {
            *c /= count;
        }
    }
    out
}

/// `x` to the power `p`, by multiplications for the whole powers the config allows.
fn power(x: f32, p: f64) -> f32 {
    match p {
        1.0 => x,
        2.0 => x * x,
        3.0 => x * x * x,
        4.0 => (x * x) * (x * x),
        _ => x.powf(p as f32),
    }
}

/// The mean of `x` [H, W] over the k×k window around each pixel, the frame's edge counting only
/// the pixels inside it, into `out` (a row pass into `rows`, then a column pass).
fn box_mean(x: &[f32], rows: &mut [f32], out: &mut [f32], (h, w): (usize, usize), k: usize, inv_count: &[f32]) {
    let r = k / 2;
    for y in 0..h {
        let (src, dst) = (&x[y * w..(y + 1) * w], &mut rows[y * w..(y + 1) * w]);
        for (xo, d) in dst.iter_mut().enumerate() {
            *d = src[xo.saturating_sub(r)..(xo + r + 1).min(w)].iter().sum();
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
