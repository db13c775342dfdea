//! Differentiable soft-DTW (Cuturi & Blondel 2017) as a candle op on a cost
//! matrix: the value is R[n][m] of the soft-min recursion, the gradient the
//! expected alignment matrix E from the backward recursion.

use candle_core::{CpuStorage, CustomOp1, CustomOp2, Layout, Result, Shape, Tensor};

struct SoftDtw {
    gamma: f64,
    /// The forward's input and tables, for the backward that follows it.
    saved: std::sync::Mutex<Option<(Vec<f64>, Tables)>>,
}

/// The forward recursion's table R (with a border row/column of +∞ and
/// R[0][0] = 0) and, per cell, the soft-min weights of its three
/// predecessors (diagonal, above, left): the backward recursion's factors
/// exp((R[s] − R[c] − D[s])/γ) are exactly these weights, so it needs no
/// exponentials of its own.
struct Tables {
    r: Vec<f64>,
    p: Vec<[f64; 3]>,
    n: usize,
    m: usize,
}

fn forward(d: &[f64], n: usize, m: usize, g: f64) -> Tables {
    let w = m + 1;
    let mut r = vec![f64::INFINITY; (n + 1) * w];
    let mut p = vec![[0f64; 3]; (n + 1) * w];
    r[0] = 0.0;
    // Anti-diagonal by anti-diagonal (i + j = s): the cells of one depend
    // only on the two before it, so the exponentials and logarithms of
    // neighbouring cells overlap in the CPU instead of each cell waiting for
    // its left neighbour's (row order: one long chain of exp → ln → exp).
    // Every cell computes the same arithmetic as in row order.
    for s in 2..=n + m {
        for i in s.saturating_sub(m).max(1)..=(s - 1).min(n) {
            let j = s - i;
            let x = [r[(i - 1) * w + j - 1], r[(i - 1) * w + j], r[i * w + j - 1]];
            let lo = x[0].min(x[1]).min(x[2]);
            let c = i * w + j;
            if !lo.is_finite() {
                r[c] = lo;
                continue;
            }
            // A predecessor more than 40γ above the minimum weighs < e⁻⁴⁰: 0
            // (the exponential is most of the recursion's cost, and with a
            // small γ most predecessors are far above the minimum).
            let e = x.map(|v| {
                let a = (v - lo) / g;
                if a == 0.0 {
                    1.0
                } else if a > 40.0 {
                    0.0
                } else {
                    (-a).exp()
                }
            });
            let sum = e[0] + e[1] + e[2];
            r[c] = d[(i - 1) * m + (j - 1)] + lo - g * sum.ln();
            p[c] = e.map(|v| v / sum);
        }
    }
    Tables { r, p, n, m }
}

impl Tables {
    fn value(&self) -> f64 {
        self.r[self.n * (self.m + 1) + self.m]
    }

    /// ∂R[n][m]/∂D: the expected alignment, by the backward recursion
    /// (Algorithm 2 of the paper) on the stored weights.
    fn gradient(&self) -> Vec<f64> {
        let (n, m) = (self.n, self.m);
        let w = m + 1;
        let mut e = vec![0f64; (n + 1) * w];
        e[n * w + m] = 1.0;
        for i in (1..=n).rev() {
            for j in (1..=m).rev() {
                if i == n && j == m {
                    continue;
                }
                let mut v = 0.0;
                if i < n {
                    v += e[(i + 1) * w + j] * self.p[(i + 1) * w + j][1];
                }
                if j < m {
                    v += e[i * w + j + 1] * self.p[i * w + j + 1][2];
                }
                if i < n && j < m {
                    v += e[(i + 1) * w + j + 1] * self.p[(i + 1) * w + j + 1][0];
                }
                e[i * w + j] = v;
            }
        }
        let mut out = vec![0f64; n * m];
        for i in 1..=n {
            out[(i - 1) * m..i * m].copy_from_slice(&e[i * w + 1..i * w + 1 + m]);
        }
        out
    }
}

impl CustomOp1 for SoftDtw {
    fn name(&self) -> &'static str {
        "soft-dtw"
    }
    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let (d, n, m) = costs(s, l)?;
        let t = forward(&d, n, m, self.gamma);
        let v = t.value();
        *self.saved.lock().unwrap_or_else(|e| e.into_inner()) = Some((d, t));
        let st = match s {
            CpuStorage::F64(_) => CpuStorage::F64(vec![v]),
            _ => CpuStorage::F32(vec![v as f32]),
        };
        Ok((st, Shape::from(())))
    }
    fn bwd(&self, arg: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let (n, m) = arg.dims2()?;
        let d: Vec<f64> = arg.to_dtype(candle_core::DType::F64)?.flatten_all()?.to_vec1()?;
        let cached = self.saved.lock().unwrap_or_else(|e| e.into_inner()).take();
        let t = match cached {
            Some((x, t)) if x == d => t,
            _ => forward(&d, n, m, self.gamma),
        };
        let e = Tensor::from_vec(t.gradient(), (n, m), arg.device())?.to_dtype(arg.dtype())?;
        Ok(Some(e.broadcast_mul(grad)?))
    }
}

/// Soft-DTW value of a cost matrix (n, m) with smoothing γ > 0.
pub fn soft_dtw(cost: &Tensor, gamma: f64) -> Result<Tensor> {
    cost.contiguous()?.apply_op1(SoftDtw { gamma, saved: Default::default() })
}

/// The cost matrix of a storage as f64 (contiguous f32 or f64).
fn costs(s: &CpuStorage, l: &Layout) -> Result<(Vec<f64>, usize, usize)> {
    let (n, m) = l.shape().dims2()?;
    let Some((a, b)) = l.contiguous_offsets() else { candle_core::bail!("soft-dtw: contiguous input expected") };
    let d = match s {
        CpuStorage::F32(v) => v[a..b].iter().map(|&x| x as f64).collect(),
        CpuStorage::F64(v) => v[a..b].to_vec(),
        _ => candle_core::bail!("soft-dtw: f32/f64 only"),
    };
    Ok((d, n, m))
}

/// Two soft-DTWs side by side, each recursion on its own core
/// ([`crate::parallel::join`]): re-navigation's two alignments, whose
/// recursions are serial chains of exponentials (a few percent of an
/// iteration each, on one core while the other waited).
struct SoftDtwPair {
    gamma: f64,
    /// Each forward's input and tables, for the backward that follows it.
    saved: std::sync::Mutex<Option<[Saved; 2]>>,
}

/// A cost matrix and its forward tables.
type Saved = (Vec<f64>, Tables);

/// `forward` of both cost matrices at once.
fn forward_pair(a: (&[f64], usize, usize), b: (&[f64], usize, usize), g: f64) -> [Tables; 2] {
    let second = std::sync::Mutex::new(None);
    let mut first = None;
    crate::parallel::join(|| first = Some(forward(a.0, a.1, a.2, g)), || *second.lock().unwrap_or_else(|e| e.into_inner()) = Some(forward(b.0, b.1, b.2, g)));
    let second = second.into_inner().unwrap_or_else(|e| e.into_inner());
    [first.expect("join ran the first"), second.expect("join ran the second")]
}

impl CustomOp2 for SoftDtwPair {
    fn name(&self) -> &'static str {
        "soft-dtw-pair"
    }
    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout) -> Result<(CpuStorage, Shape)> {
        let ((da, na, ma), (db, nb, mb)) = (costs(s1, l1)?, costs(s2, l2)?);
        let [ta, tb] = forward_pair((&da, na, ma), (&db, nb, mb), self.gamma);
        let v = [ta.value(), tb.value()];
        *self.saved.lock().unwrap_or_else(|e| e.into_inner()) = Some([(da, ta), (db, tb)]);
        let st = match s1 {
            CpuStorage::F64(_) => CpuStorage::F64(v.to_vec()),
            _ => CpuStorage::F32(v.map(|x| x as f32).to_vec()),
        };
        Ok((st, Shape::from(2)))
    }
    fn bwd(&self, a: &Tensor, b: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let (da, db): (Vec<f64>, Vec<f64>) =
            (a.to_dtype(candle_core::DType::F64)?.flatten_all()?.to_vec1()?, b.to_dtype(candle_core::DType::F64)?.flatten_all()?.to_vec1()?);
        let ((na, ma), (nb, mb)) = (a.dims2()?, b.dims2()?);
        let tables = match self.saved.lock().unwrap_or_else(|e| e.into_inner()).take() {
            Some([(x, ta), (y, tb)]) if x == da && y == db => [ta, tb],
            _ => forward_pair((&da, na, ma), (&db, nb, mb), self.gamma),
        };
        let [ta, tb] = &tables;
        let (mut ga, gb) = (None, std::sync::Mutex::new(None));
        crate::parallel::join(|| ga = Some(ta.gradient()), || *gb.lock().unwrap_or_else(|e| e.into_inner()) = Some(tb.gradient()));
        let gb = gb.into_inner().unwrap_or_else(|e| e.into_inner());
        let (ga, gb) = (ga.expect("join ran the first"), gb.expect("join ran the second"));
        let g = grad.to_dtype(a.dtype())?;
        let ea = Tensor::from_vec(ga, (na, ma), a.device())?.to_dtype(a.dtype())?.broadcast_mul(&g.narrow(0, 0, 1)?.reshape(())?)?;
        let eb = Tensor::from_vec(gb, (nb, mb), b.device())?.to_dtype(b.dtype())?.broadcast_mul(&g.narrow(0, 1, 1)?.reshape(())?)?;
        Ok((Some(ea), Some(eb)))
    }
}

/// [`soft_dtw`] of two cost matrices (of the same dtype) at once, one on
/// each core: a (2,) tensor of their values, differentiable in both.
pub fn soft_dtw_pair(a: &Tensor, b: &Tensor, gamma: f64) -> Result<Tensor> {
    if a.dtype() != b.dtype() {
        candle_core::bail!("soft-dtw pair: {:?} and {:?} costs", a.dtype(), b.dtype());
    }
    a.contiguous()?.apply_op2(&b.contiguous()?, SoftDtwPair { gamma, saved: Default::default() })
}

/// Squared Euclidean cost between rows of x (n, d) and y (m, d).
pub fn sq_dist(x: &Tensor, y: &Tensor) -> Result<Tensor> {
    let (n, m) = (x.dim(0)?, y.dim(0)?);
    let xx = x.sqr()?.sum_keepdim(1)?.broadcast_as((n, m))?;
    let yy = y.sqr()?.sum_keepdim(1)?.t()?.broadcast_as((n, m))?;
    let xy = x.matmul(&y.t()?)?;
    (xx + yy)? - (xy * 2.0)?
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    /// Brute force: −γ log Σ over all monotone alignment paths of exp(−cost/γ).
    fn brute(d: &[f64], n: usize, m: usize, g: f64) -> f64 {
        fn walk(i: usize, j: usize, acc: f64, d: &[f64], n: usize, m: usize, out: &mut Vec<f64>) {
            let acc = acc + d[i * m + j];
            if i == n - 1 && j == m - 1 {
                out.push(acc);
                return;
            }
            if i + 1 < n {
                walk(i + 1, j, acc, d, n, m, out);
            }
            if j + 1 < m {
                walk(i, j + 1, acc, d, n, m, out);
            }
            if i + 1 < n && j + 1 < m {
                walk(i + 1, j + 1, acc, d, n, m, out);
            }
        }
        let mut costs = vec![];
        walk(0, 0, 0.0, d, n, m, &mut costs);
        -g * costs.iter().map(|c| (-c / g).exp()).sum::<f64>().ln()
    }

    fn softmin(a: f64, b: f64, c: f64, g: f64) -> f64 {
        let m = a.min(b).min(c);
        if !m.is_finite() {
            return m;
        }
        m - g * ((-(a - m) / g).exp() + (-(b - m) / g).exp() + (-(c - m) / g).exp()).ln()
    }

    /// The plain recursions of the paper (forward table, then Algorithm 2
    /// with its exponentials), which the stored-weight version replaces.
    fn algorithm2(d: &[f64], n: usize, m: usize, g: f64) -> Vec<f64> {
        let w0 = m + 1;
        let mut r0 = vec![f64::INFINITY; (n + 1) * w0];
        r0[0] = 0.0;
        for i in 1..=n {
            for j in 1..=m {
                r0[i * w0 + j] = d[(i - 1) * m + (j - 1)] + softmin(r0[(i - 1) * w0 + j - 1], r0[(i - 1) * w0 + j], r0[i * w0 + j - 1], g);
            }
        }
        let w = m + 2;
        let mut r = vec![f64::NEG_INFINITY; (n + 2) * w];
        for i in 0..=n {
            for j in 0..=m {
                r[i * w + j] = r0[i * (m + 1) + j];
            }
        }
        for i in 1..=n {
            r[i * w + m + 1] = f64::NEG_INFINITY;
        }
        for j in 1..=m {
            r[(n + 1) * w + j] = f64::NEG_INFINITY;
        }
        r[(n + 1) * w + m + 1] = r[n * w + m];
        let dd = |i: usize, j: usize| if i >= 1 && i <= n && j >= 1 && j <= m { d[(i - 1) * m + (j - 1)] } else { 0.0 };
        let mut e = vec![0f64; (n + 2) * w];
        e[(n + 1) * w + m + 1] = 1.0;
        for i in (1..=n).rev() {
            for j in (1..=m).rev() {
                let rij = r[i * w + j];
                let term = |ri: usize, rj: usize| -> f64 {
                    let rn = r[ri * w + rj];
                    if rn == f64::NEG_INFINITY || !rij.is_finite() {
                        return 0.0;
                    }
                    ((rn - rij - dd(ri, rj)) / g).exp() * e[ri * w + rj]
                };
                e[i * w + j] = term(i + 1, j) + term(i, j + 1) + term(i + 1, j + 1);
            }
        }
        let mut out = vec![0f64; n * m];
        for i in 1..=n {
            for j in 1..=m {
                out[(i - 1) * m + (j - 1)] = e[i * w + j];
            }
        }
        out
    }

    /// R[n][m] by the plain row-order recursion.
    fn row_order_value(d: &[f64], n: usize, m: usize, g: f64) -> f64 {
        let w = m + 1;
        let mut r = vec![f64::INFINITY; (n + 1) * w];
        r[0] = 0.0;
        for i in 1..=n {
            for j in 1..=m {
                r[i * w + j] = d[(i - 1) * m + (j - 1)] + softmin(r[(i - 1) * w + j - 1], r[(i - 1) * w + j], r[i * w + j - 1], g);
            }
        }
        r[n * w + m]
    }

    #[test]
    fn diagonal_order_gives_the_row_order_value() {
        for (n, m) in [(1, 1), (1, 9), (9, 1), (40, 57), (57, 40), (128, 128)] {
            let d: Vec<f64> = (0..n * m).map(|k| ((k * 7919) % 101) as f64 * 0.01).collect();
            for g in [0.1, 1.0] {
                let (got, want) = (forward(&d, n, m, g).value(), row_order_value(&d, n, m, g));
                assert!((got - want).abs() <= 1e-9 * want.abs().max(1.0), "{n}×{m} γ={g}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn stored_weights_give_the_papers_gradient() {
        let (n, m) = (23, 31);
        let d: Vec<f64> = (0..n * m).map(|k| ((k * 7919) % 101) as f64 * 0.05).collect();
        for g in [0.1, 1.0] {
            let want = algorithm2(&d, n, m, g);
            let got = forward(&d, n, m, g).gradient();
            let diff = want.iter().zip(&got).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(diff < 1e-9, "γ={g}: gradients differ by {diff}");
        }
    }

    #[test]
    fn a_pair_is_two_soft_dtws() {
        use candle_core::{Device, Var};
        let dev = Device::Cpu;
        let a = Var::from_tensor(&Tensor::rand(0f32, 2.0, (7, 5), &dev).unwrap()).unwrap();
        let b = Var::from_tensor(&Tensor::rand(0f32, 2.0, (4, 9), &dev).unwrap()).unwrap();
        let (g, w) = (0.3, Tensor::new(&[0.7f32, -1.3], &dev).unwrap());
        let pair = super::soft_dtw_pair(a.as_tensor(), b.as_tensor(), g).unwrap();
        let one = Tensor::stack(&[soft_dtw(a.as_tensor(), g).unwrap(), soft_dtw(b.as_tensor(), g).unwrap()], 0).unwrap();
        assert_eq!(pair.to_vec1::<f32>().unwrap(), one.to_vec1::<f32>().unwrap());
        let (gp, g1) = ((pair * &w).unwrap().sum_all().unwrap().backward().unwrap(), (one * &w).unwrap().sum_all().unwrap().backward().unwrap());
        for v in [&a, &b] {
            let d = (gp.get(v.as_tensor()).unwrap() - g1.get(v.as_tensor()).unwrap()).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
            assert!(d < 1e-6, "gradients differ by {d}");
        }
        assert!(super::soft_dtw_pair(a.as_tensor(), &b.as_tensor().to_dtype(candle_core::DType::F64).unwrap(), g).is_err());
    }

    #[test]
    fn value_and_gradient_match_brute_force() {
        let (n, m) = (3, 4);
        let d: Vec<f64> = (0..n * m).map(|k| ((k * 7919) % 13) as f64 * 0.3 + 0.1).collect();
        for g in [0.1, 1.0, 3.0] {
            let t = Tensor::from_vec(d.clone(), (n, m), &Device::Cpu).unwrap();
            let v = soft_dtw(&t, g).unwrap().to_scalar::<f64>().unwrap();
            assert!((v - brute(&d, n, m, g)).abs() < 1e-9, "γ={g}: {v} vs {}", brute(&d, n, m, g));
            // Gradient against central differences of the brute force.
            let var = Var::from_tensor(&t).unwrap();
            let grads = soft_dtw(var.as_tensor(), g).unwrap().backward().unwrap();
            let got: Vec<f64> = grads.get(var.as_tensor()).unwrap().flatten_all().unwrap().to_vec1().unwrap();
            for k in 0..n * m {
                let (mut a, mut b) = (d.clone(), d.clone());
                a[k] += 1e-5;
                b[k] -= 1e-5;
                let fd = (brute(&a, n, m, g) - brute(&b, n, m, g)) / 2e-5;
                assert!((got[k] - fd).abs() < 1e-5, "γ={g} k={k}: {} vs {fd}", got[k]);
            }
        }
    }

    #[test]
    fn approaches_hard_dtw_for_small_gamma() {
        // Identical sequences: the diagonal path costs 0.
        let x = Tensor::new(&[[0f32], [1.0], [2.0], [3.0]], &Device::Cpu).unwrap();
        let c = sq_dist(&x, &x).unwrap();
        let v = soft_dtw(&c, 1e-3).unwrap().to_scalar::<f32>().unwrap();
        assert!(v.abs() < 0.01, "{v}");
        let cv: Vec<f32> = c.flatten_all().unwrap().to_vec1().unwrap();
        assert_eq!(cv[1], 1.0);
        assert_eq!(cv[3], 9.0);
    }
}
