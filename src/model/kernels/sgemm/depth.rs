//! Which input columns a micro-tile sums over. The decoder's hidden layers
//! read the output of a ReLU, where half or more of the values are exactly
//! zero — and neighbouring frames (a tile's rows) are zero in mostly the
//! same columns. A tile then sums only over the columns that are not zero
//! in every one of its rows: the same sums in the same order as the full
//! product (only exact zeros are left out), for a fraction of the work.

/// The depth indices a micro-tile runs over, in increasing order.
pub(crate) trait Depth: Copy {
    /// How many.
    fn len(self) -> usize;
    /// The j-th (j < `len`): the weights' row.
    ///
    /// # Safety
    /// j < `self.len()`.
    unsafe fn at(self, j: usize) -> usize;
    /// Where the j-th is in a row of the input: the same column, unless the
    /// input's listed columns were gathered side by side ([`Gathered`]).
    ///
    /// # Safety
    /// j < `self.len()`.
    #[inline(always)]
    unsafe fn x_at(self, j: usize) -> usize {
        // SAFETY: the caller's contract.
        unsafe { self.at(j) }
    }
}

/// Every column 0..k.
#[derive(Clone, Copy)]
pub(crate) struct All(pub usize);

impl Depth for All {
    #[inline(always)]
    fn len(self) -> usize {
        self.0
    }
    #[inline(always)]
    unsafe fn at(self, j: usize) -> usize {
        j
    }
}

/// The listed columns.
#[derive(Clone, Copy)]
pub(crate) struct Listed<'a>(pub &'a [u32]);

impl Depth for Listed<'_> {
    #[inline(always)]
    fn len(self) -> usize {
        self.0.len()
    }
    #[inline(always)]
    unsafe fn at(self, j: usize) -> usize {
        // SAFETY: j < len (the caller's contract).
        unsafe { *self.0.get_unchecked(j) as usize }
    }
}

/// The listed columns, whose input values were copied side by side: the
/// j-th is the weights' row `list[j]` and the input's column j. A tile of
/// many rows then reads its input as it reads a full one (one pointer a
/// row, stepping by one), where indexing every row through the list ran out
/// of registers (the bf16 kernel's twelve rows).
#[derive(Clone, Copy)]
pub(crate) struct Gathered<'a>(pub &'a [u32]);

impl Depth for Gathered<'_> {
    #[inline(always)]
    fn len(self) -> usize {
        self.0.len()
    }
    #[inline(always)]
    unsafe fn at(self, j: usize) -> usize {
        // SAFETY: j < len (the caller's contract).
        unsafe { *self.0.get_unchecked(j) as usize }
    }
    #[inline(always)]
    unsafe fn x_at(self, j: usize) -> usize {
        j
    }
}

/// A micro-tile sums over its listed columns when they are at most this
/// fraction (in eighths) of the depth; denser lists run the full depth,
/// where the kernel's addressing is simplest.
const LISTED_MAX_EIGHTHS: usize = 7;

/// Whether a tile of depth `k` sums over `listed` rather than every column.
pub(crate) fn worth_listing(listed: &[u32], k: usize) -> bool {
    listed.len() * 8 <= k * LISTED_MAX_EIGHTHS
}

/// The `listed` columns of `rows` rows of x (row i from `x[i·ldx]`) side
/// by side, row after row, into `out` (cleared first): a tile's input over
/// [`Gathered`], `listed.len()` values a row.
pub(crate) fn gather<T: Copy>(x: &[T], ldx: usize, rows: usize, listed: &[u32], out: &mut Vec<T>) {
    out.clear();
    for i in 0..rows {
        let row = &x[i * ldx..];
        out.extend(listed.iter().map(|&c| row[c as usize]));
    }
}

/// The columns c < k where at least one of the `rows` rows of x (row i
/// from `x[i·ldx]`) is not zero, written into `idx` (cleared first), in
/// increasing order.
pub(crate) fn nonzero_columns(x: &[f32], ldx: usize, rows: usize, k: usize, idx: &mut Vec<u32>) {
    // A negative zero is a zero, a NaN is kept.
    nonzero_words(x, ldx, rows, k, f32::to_bits, 0x7fff_ffff, idx);
}

/// [`nonzero_columns`] over 32-bit words: a column counts where some row's
/// word, `bits` of it, has a bit of `mask` set (for two bf16 values in one
/// word, 0x7fff_7fff: either value not a zero of either sign).
pub(crate) fn nonzero_words<T: Copy>(x: &[T], ldx: usize, rows: usize, k: usize, bits: impl Fn(T) -> u32, mask: u32, idx: &mut Vec<u32>) {
    assert!(rows == 0 || x.len() >= (rows - 1) * ldx + k, "nonzero_columns: x shorter than its rows");
    idx.clear();
    idx.resize(k, 0);
    // First the rows' bit patterns OR-ed column by column, each row read
    // front to back (a plain integer OR that vectorises, over memory the
    // prefetcher sees coming: this scan is the first touch of the rows, so
    // it takes their cache misses for the tile that follows).
    for i in 0..rows {
        for (b, &v) in idx.iter_mut().zip(&x[i * ldx..i * ldx + k]) {
            *b |= bits(v);
        }
    }
    // Then, in place, the columns with a bit of `mask`, without branches:
    // each index is written and kept only if it counts. `n ≤ c`, so the
    // write lands on a slot already read.
    let mut n = 0;
    for c in 0..k {
        let keep = idx[c] & mask != 0;
        idx[n] = c as u32;
        n += keep as usize;
    }
    idx.truncate(n);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_the_columns_some_row_uses() {
        // 3 rows of 21 columns (two full steps and a tail), row stride 25.
        let (rows, k, ldx) = (3, 21, 25);
        let mut x = vec![0f32; (rows - 1) * ldx + k];
        for (i, c) in [(0, 0), (1, 0), (2, 7), (1, 9), (0, 16), (2, 20), (1, 15)] {
            x[i * ldx + c] = 1.0 + c as f32;
        }
        // Beyond k in a row's stride: never read as a column.
        x[ldx - 1] = 5.0;
        // A negative zero is a zero; a NaN is not (it must reach the sum).
        x[2 * ldx + 3] = -0.0;
        x[4] = f32::NAN;
        let mut idx = vec![99];
        nonzero_columns(&x, ldx, rows, k, &mut idx);
        assert_eq!(idx, vec![0, 4, 7, 9, 15, 16, 20]);
        nonzero_columns(&x, ldx, 0, k, &mut idx);
        assert!(idx.is_empty());
        let dense = vec![0.5f32; k];
        nonzero_columns(&dense, k, 1, k, &mut idx);
        assert_eq!(idx, (0..k as u32).collect::<Vec<_>>());
        // bf16 pairs: a word counts when either half is not a zero.
        let words = [0x8000_8000u32, 0x0000_3f80, 0x3f80_0000, 0, 0x8000_0000];
        nonzero_words(&words, 5, 1, 5, |w| w, 0x7fff_7fff, &mut idx);
        assert_eq!(idx, vec![1, 2]);
    }
}
