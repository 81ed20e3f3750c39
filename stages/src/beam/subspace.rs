//! The lowest eigenpairs of a banded symmetric-definite pencil `(K, M)` by
//! shift-invert subspace iteration with Rayleigh–Ritz (Bathe & Wilson,
//! *Numerical Methods in Finite Element Analysis*, §9.3), working on the
//! band only.
//!
//! Three things make it a solver for every mesh and mode count rather than
//! for the neighbourhood of one study:
//!
//! * **A block that adapts.** `(K − σM)⁻¹M` damps mode `i` by `1/(λᵢ − σ)`,
//!   so a block of many vectors is numerically rank-deficient after one
//!   step (λ₆₀/λ₁ ≈ 10⁷ for a beam). Its `M`-orthonormalisation is SVQB
//!   (Stathopoulos & Wu, *SIAM J. Sci. Comput.* 23, 2002): an
//!   eigendecomposition of the Gram matrix, repeated until orthonormal to
//!   working precision, in which directions the block no longer spans are
//!   replaced by fresh vectors instead of being divided by a rounding error.
//! * **Locking.** A converged Ritz vector leaves the block; the block is
//!   kept `M`-orthogonal to it. The Rayleigh–Ritz matrix then no longer holds
//!   the lowest modes' large `1/(λ − σ)`, whose rounding otherwise sets a
//!   floor of ε·λᵢ/λ₁ under the higher modes' residuals.
//! * **Refined solves** once the plain iteration has converged as far as its
//!   solves allow (`Operator::solve`): the low modes of a fine mesh keep
//!   all their digits, where a plain Cholesky factor is exact only for a
//!   perturbed `K` (an error up to ε·n⁴ on λ₁).

use crate::beam::banded::{BandedCholesky, SymBanded, accurate_residual};
use crate::beam::modal::{Eigenpairs, dense_eigenpairs};
use crate::error::{Error, Result};
use crate::random::SplitMix64;
use faer::{Mat, Side};

/// Tolerance on the backward error `‖A⁻¹M x − θ x‖_M / θ` of a Ritz pair
/// `(θ, x)` of the shift-inverted operator, `θ = 1/(λ − σ)`, at which a mode
/// is locked. Eigenvalue errors go as its square.
pub(crate) const SUBSPACE_TOLERANCE: f64 = 1e-10;
/// The plain iteration hands over to refined solves at this backward error
/// (or when it stops improving): its own floor is about ε·cond(K − σM).
const PLAIN_TOLERANCE: f64 = 1e-8;
/// A residual that stops falling with refined solves is the rounding of the
/// Rayleigh–Ritz step itself (largest for rigid-body modes, whose shifted
/// eigenvalues are tiny against the rest of the block); below this level it
/// is accepted, since eigenvalue errors go as its square.
pub(crate) const STALL_TOLERANCE: f64 = 1e-9;
const MAX_ITERATIONS: usize = 300;
/// A Gram eigenvalue below this fraction of the largest is a direction the
/// block no longer spans: dividing by its square root would amplify
/// rounding by more than 10⁵, so the direction is replaced instead.
const LOST_DIRECTION: f64 = 1e-10;
/// A block this close to `M`-orthonormal is made so to working precision by
/// one more pass.
const NEARLY_ORTHONORMAL: f64 = 1e-8;
/// At most this many refinement steps per solve; each gains about
/// −log₁₀(ε·cond) digits, three or more on any mesh this crate accepts.
const REFINEMENT_STEPS: usize = 8;

/// Deterministic pseudo-random vectors, so results depend on nothing but
/// the model, replacements included.
struct Directions(SplitMix64);

impl Directions {
    fn block(&mut self, n: usize, p: usize) -> Mat<f64> {
        Mat::from_fn(n, p, |_, _| self.0.symmetric())
    }
}

/// `A = K − σM`, factored, with solves polished by iterative refinement
/// against double-double residuals on the original matrices, so a solve is
/// accurate to working precision although `K − σM` has condition ~1/ε
/// (Wilkinson; Demmel, *Applied Numerical Linear Algebra*, §2.5).
struct Operator<'a> {
    k: &'a SymBanded,
    m: &'a SymBanded,
    sigma: f64,
    factor: BandedCholesky,
}

impl<'a> Operator<'a> {
    /// Factors `K − σM`; `singular` moves σ just below zero (free supports).
    fn new(k: &'a SymBanded, m: &'a SymBanded, singular: bool) -> Result<Self> {
        let n = k.n();
        let sigma = if singular {
            // Below the lowest flexible mode: for a beam λ₁ is of the order
            // of (diagonal ratio)·n⁻⁴, so this shift is small against it yet
            // far enough from the rigid-body modes at 0 to factor stably.
            let ratio = (0..n)
                .map(|i| k.get(i, i) / m.get(i, i))
                .fold(0.0, f64::max);
            -ratio / (n as f64).powi(4)
        } else {
            0.0
        };
        let shifted = if sigma == 0.0 {
            k.cholesky()
        } else {
            k.minus_scaled(sigma, m).cholesky()
        };
        let factor = shifted.map_err(|e| match e {
            Error::Numerical { detail, .. } => Error::numerical(
                "factorising K − σM for the subspace iteration",
                format!("{detail} (is the model restrained as its supports say?)"),
            ),
            other => other,
        })?;
        Ok(Operator {
            k,
            m,
            sigma,
            factor,
        })
    }

    /// `A⁻¹ b`; the first `refined` columns polished to working precision.
    fn solve(&self, b: &Mat<f64>, refined: usize) -> Mat<f64> {
        let mut y = b.clone();
        self.factor.solve_mat_in_place(&mut y);
        let mut r = vec![0.0; b.nrows()];
        let shift = [(-self.sigma, self.m)];
        let terms: Vec<(f64, &SymBanded)> = std::iter::once((1.0, self.k))
            .chain(shift.into_iter().filter(|_| self.sigma != 0.0))
            .collect();
        for j in 0..refined {
            let mut previous = f64::INFINITY;
            for _ in 0..REFINEMENT_STEPS {
                accurate_residual(&terms, y.col_as_slice(j), b.col_as_slice(j), &mut r);
                self.factor.solve_in_place(&mut r);
                let yj = y.col_as_slice_mut(j);
                let (mut dmax, mut ymax) = (0.0f64, 0.0f64);
                for (yi, ri) in yj.iter_mut().zip(&r) {
                    *yi += ri;
                    dmax = dmax.max(ri.abs());
                    ymax = ymax.max(yi.abs());
                }
                // Done at the rounding of y, or once corrections stop shrinking.
                if dmax <= 2.0 * f64::EPSILON * ymax || dmax > 0.5 * previous {
                    break;
                }
                previous = dmax;
            }
        }
        y
    }
}

/// A block `Y` with `M Y` beside it, kept consistent through every column
/// operation.
struct Block {
    y: Mat<f64>,
    my: Mat<f64>,
}

impl Block {
    /// Fresh directions `y`, with their product.
    fn fresh(m: &SymBanded, y: Mat<f64>) -> Block {
        Block {
            my: m.mul_mat(&y),
            y,
        }
    }

    fn empty(n: usize) -> Block {
        Block {
            y: Mat::zeros(n, 0),
            my: Mat::zeros(n, 0),
        }
    }

    /// Right-multiplies both by `w`.
    fn combine(&mut self, w: &Mat<f64>) {
        self.y = &self.y * w;
        self.my = &self.my * w;
    }

    /// Columns `from..` of the block.
    fn tail(&self, from: usize) -> Block {
        let w = self.y.ncols() - from;
        Block {
            y: self.y.subcols(from, w).to_owned(),
            my: self.my.subcols(from, w).to_owned(),
        }
    }

    /// The block with `extra`'s columns appended.
    fn append(&self, extra: &Block) -> Block {
        let join = |a: &Mat<f64>, b: &Mat<f64>| {
            Mat::from_fn(a.nrows(), a.ncols() + b.ncols(), |i, j| {
                if j < a.ncols() {
                    a[(i, j)]
                } else {
                    b[(i, j - a.ncols())]
                }
            })
        };
        Block {
            y: join(&self.y, &extra.y),
            my: join(&self.my, &extra.my),
        }
    }

    /// Removes the components along the locked vectors (`M`-orthonormal),
    /// twice: once is not enough when they are large ("twice is enough",
    /// Giraud, Langou & Rozložník, 2005).
    fn deflate(&mut self, locked: &Block) {
        if locked.y.ncols() == 0 {
            return;
        }
        for _ in 0..2 {
            let c = locked.y.transpose() * &self.my;
            self.y -= &locked.y * &c;
            self.my -= &locked.my * &c;
        }
    }
}

/// The largest deviation of a Gram matrix from the identity.
fn distance_from_identity(g: &Mat<f64>) -> f64 {
    let p = g.nrows();
    (0..p)
        .flat_map(|i| (0..p).map(move |j| (i, j)))
        .map(|(i, j)| (g[(i, j)] - if i == j { 1.0 } else { 0.0 }).abs())
        .fold(0.0, f64::max)
}

/// Makes the block `M`-orthonormal and `M`-orthogonal to `locked`, keeping
/// its width: SVQB passes until a pass starts from a block orthonormal to
/// [`NEARLY_ORTHONORMAL`] (and so ends at working precision), each
/// direction the block no longer spans replaced by a fresh one.
fn orthonormalise(
    block: &mut Block,
    locked: &Block,
    m: &SymBanded,
    directions: &mut Directions,
) -> Result<()> {
    let (n, width) = (block.y.nrows(), block.y.ncols());
    let failed = |detail: String| Error::numerical("orthonormalising the subspace block", detail);
    for _ in 0..8 {
        block.deflate(locked);
        let gram = block.y.transpose() * &block.my;
        let nearly = distance_from_identity(&gram) <= NEARLY_ORTHONORMAL;
        // Unit columns first (the scaling SVQB prescribes): the spread of
        // the columns' norms is not a loss of rank.
        let scale: Vec<f64> = (0..width)
            .map(|j| match gram[(j, j)] {
                d if d.is_finite() && d > 0.0 => d.sqrt().recip(),
                _ => 0.0,
            })
            .collect();
        let scaled = Mat::from_fn(width, width, |i, j| {
            0.5 * (gram[(i, j)] + gram[(j, i)]) * scale[i] * scale[j]
        });
        let evd = scaled
            .self_adjoint_eigen(Side::Lower)
            .map_err(|e| failed(format!("{e:?}")))?;
        let theta: Vec<f64> = evd.S().column_vector().iter().copied().collect();
        let largest = theta.iter().copied().fold(0.0, f64::max);
        if !(largest.is_finite() && largest > 0.0) {
            return Err(failed(format!(
                "its Gram matrix has largest eigenvalue {largest:e}"
            )));
        }
        let kept: Vec<usize> = (0..width)
            .filter(|&j| theta[j] > LOST_DIRECTION * largest)
            .collect();
        let u = evd.U();
        let w = Mat::from_fn(width, kept.len(), |i, c| {
            u[(i, kept[c])] * scale[i] / theta[kept[c]].sqrt()
        });
        block.combine(&w);
        if kept.len() < width {
            let fresh = Block::fresh(m, directions.block(n, width - kept.len()));
            *block = block.append(&fresh);
        } else if nearly {
            return Ok(());
        }
    }
    let gram = block.y.transpose() * &block.my;
    Err(failed(format!(
        "the block stayed off orthonormal by {:.1e}",
        distance_from_identity(&gram)
    )))
}

/// The Ritz pairs of a block in the inverted operator: `x = Y U`, `M x`,
/// `z = A⁻¹ M x` (what the next step would solve for, so it is not solved
/// twice) and `θ` descending, i.e. `λ = σ + 1/θ` ascending.
struct Ritz {
    x: Mat<f64>,
    mx: Mat<f64>,
    z: Mat<f64>,
    theta: Vec<f64>,
}

/// Rayleigh–Ritz of `A⁻¹M` on an `M`-orthonormal block: `H = (MY)ᵀ A⁻¹MY`.
/// In the inverted operator the lowest modes have the largest `θ`, so once
/// the modes below are locked, the next one's `θ` is the largest in the
/// block and its rounding is relative to itself. (The projection of `A`,
/// `Yᵀ A Y`, leaves the wanted modes' small eigenvalues a rounding of the
/// block's largest: a floor of ε·λ_p/λ₁ on λ₁.)
fn rayleigh_ritz(block: &Block, op: &Operator, refined: usize) -> Result<Ritz> {
    let p = block.y.ncols();
    let z = op.solve(&block.my, refined.min(p));
    let h = block.my.transpose() * &z;
    let h = Mat::from_fn(p, p, |i, j| 0.5 * (h[(i, j)] + h[(j, i)]));
    let evd = h
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| Error::numerical("Rayleigh–Ritz eigendecomposition", format!("{e:?}")))?;
    // Descending θ: reverse faer's ascending order.
    let u = evd.U();
    let u = Mat::from_fn(p, p, |i, j| u[(i, p - 1 - j)]);
    let s = evd.S().column_vector();
    Ok(Ritz {
        x: &block.y * &u,
        mx: &block.my * &u,
        z: &z * &u,
        theta: (0..p).map(|j| s[p - 1 - j]).collect(),
    })
}

/// The backward errors `‖A⁻¹M xᵢ − θᵢ xᵢ‖_M / θᵢ` of the first `count`
/// Ritz pairs, given `z = A⁻¹M x` and `M z` in `next`.
fn backward_errors(ritz: &Ritz, next: &Block, count: usize) -> Vec<f64> {
    (0..count)
        .map(|i| {
            let theta = ritz.theta[i];
            let (z, x) = (next.y.col_as_slice(i), ritz.x.col_as_slice(i));
            let (mz, mx) = (next.my.col_as_slice(i), ritz.mx.col_as_slice(i));
            let norm2: f64 = (0..z.len())
                .map(|r| (z[r] - theta * x[r]) * (mz[r] - theta * mx[r]))
                .sum();
            norm2.max(0.0).sqrt() / theta.abs()
        })
        .collect()
}

/// The block for `count` modes, the usual size (Bathe): convergence of
/// mode i goes as λᵢ/λ_{p+1}. When it is not smaller than the model, the
/// dense solver does the work.
pub fn block_size(count: usize) -> usize {
    (2 * count).max(count + 8)
}

/// The `count` lowest eigenpairs of the banded pencil `(K, M)`.
///
/// `K` may be singular (free supports) if the caller says so with
/// `singular`: the shift is then moved just below zero, where no eigenvalue
/// of a positive semi-definite pencil can sit.
pub fn banded_lowest_eigenpairs(
    k: &SymBanded,
    m: &SymBanded,
    count: usize,
    singular: bool,
) -> Result<Eigenpairs> {
    let n = k.n();
    if count == 0 || count > n {
        return Err(Error::numerical(
            "subspace iteration",
            format!("asked for {count} modes of a model with {n} degrees of freedom"),
        ));
    }
    if block_size(count) >= n {
        return Ok(dense_polished(k, m, count, singular)?.0);
    }
    subspace_iteration(k, m, count, singular)
}

/// Dense eigenvalues are exact for a pencil within ε·‖·‖, so mode i may be
/// off by ε·λmax/λᵢ relative: above this, a mode of a dense solution is
/// recomputed by subspace iteration.
const DENSE_ACCURACY: f64 = 1e-10;

/// The `count` lowest eigenpairs by the dense solver, the lowest of them
/// whose rounding bound ε·λmax/λᵢ exceeds `DENSE_ACCURACY` recomputed by
/// subspace iteration, as many as a block leaves room for; with how many.
/// (The modes kept from the dense solution are `M`-orthogonal to the
/// recomputed ones to their own accuracy, ε·λmax/λⱼ.)
pub fn dense_polished(
    k: &SymBanded,
    m: &SymBanded,
    count: usize,
    singular: bool,
) -> Result<(Eigenpairs, usize)> {
    let mut all = dense_eigenpairs(k.to_dense(), m.to_dense())?;
    let lambda_max = all.eigenvalues.last().copied().unwrap_or(0.0);
    all.eigenvalues.truncate(count);
    // Every mode (the usual case here) moves the vectors instead of copying.
    if count < all.vectors.ncols() {
        all.vectors = all.vectors.subcols(0, count).to_owned();
    }
    let mut pairs = all;
    let inaccurate = pairs
        .eigenvalues
        .iter()
        .take_while(|&&l| f64::EPSILON * lambda_max > DENSE_ACCURACY * l)
        .count();
    let room = (1..=inaccurate)
        .rev()
        .find(|&c| block_size(c) < k.n())
        .unwrap_or(0);
    if room > 0 {
        let low = subspace_iteration(k, m, room, singular)?;
        pairs.eigenvalues[..room].copy_from_slice(&low.eigenvalues);
        pairs.vectors.subcols_mut(0, room).copy_from(&low.vectors);
        // The dense modes above lean on the recomputed ones by their own
        // error; projected off and renormalised, the set is M-orthonormal
        // to working precision.
        if room < count {
            let mut above = Block::fresh(m, pairs.vectors.subcols(room, count - room).to_owned());
            above.deflate(&Block::fresh(m, low.vectors));
            for j in 0..above.y.ncols() {
                let norm = above
                    .y
                    .col_as_slice(j)
                    .iter()
                    .zip(above.my.col_as_slice(j))
                    .map(|(a, b)| a * b)
                    .sum::<f64>()
                    .sqrt();
                above
                    .y
                    .col_as_slice_mut(j)
                    .iter_mut()
                    .for_each(|v| *v /= norm);
            }
            pairs
                .vectors
                .subcols_mut(room, count - room)
                .copy_from(&above.y);
        }
    }
    Ok((pairs, room))
}

/// Subspace iteration proper, for a block smaller than the model.
fn subspace_iteration(
    k: &SymBanded,
    m: &SymBanded,
    count: usize,
    singular: bool,
) -> Result<Eigenpairs> {
    let (n, p) = (k.n(), block_size(count));
    debug_assert!(p < n, "a block of {p} in a model of {n}");
    let op = Operator::new(k, m, singular)?;
    let mut iteration = Iteration::start(&op, n, p)?;
    for _ in 0..MAX_ITERATIONS {
        if let Some(done) = iteration.step(&op, count)? {
            return Ok(done);
        }
    }
    Err(Error::numerical(
        "subspace iteration",
        format!(
            "no convergence to {SUBSPACE_TOLERANCE:e} in {MAX_ITERATIONS} iterations: \
             {} of {count} modes of {n} locked",
            iteration.locked_lambdas.len()
        ),
    ))
}

/// The state between steps: the active Ritz pairs and the locked ones.
struct Iteration {
    ritz: Ritz,
    locked: Block,
    locked_lambdas: Vec<f64>,
    directions: Directions,
    refine: bool,
    /// The best backward error of the next mode to lock, and how many steps
    /// since it last halved.
    best: f64,
    since_best: usize,
}

impl Iteration {
    fn start(op: &Operator, n: usize, p: usize) -> Result<Self> {
        let mut directions = Directions(SplitMix64(0x9E37_79B9_7F4A_7C15));
        let mut block = Block::fresh(op.m, directions.block(n, p));
        let locked = Block::empty(n);
        orthonormalise(&mut block, &locked, op.m, &mut directions)?;
        Ok(Iteration {
            ritz: rayleigh_ritz(&block, op, 0)?,
            locked,
            locked_lambdas: Vec::new(),
            directions,
            refine: false,
            best: f64::INFINITY,
            since_best: 0,
        })
    }

    /// One step: judge the Ritz pairs, lock the converged, then the next
    /// block `A⁻¹MX` (already solved for) orthonormalised and projected.
    /// Returns the `count` eigenpairs once all are locked.
    fn step(&mut self, op: &Operator, count: usize) -> Result<Option<Eigenpairs>> {
        let wanted = count - self.locked_lambdas.len();
        let z = std::mem::replace(&mut self.ritz.z, Mat::zeros(0, 0));
        let mut next = Block {
            my: op.m.mul_mat(&z),
            y: z,
        };
        // Judged in the deflated operator: the rounding of x along a locked
        // mode comes back from the solve amplified by θ₁/θᵢ (ε·λᵢ/λ₁, 1e-9
        // by mode 30 of a cantilever), but is projected out of the block.
        next.deflate(&self.locked);
        let errors = backward_errors(&self.ritz, &next, wanted);
        let converged = self.judge(&errors)?;
        if converged > 0 {
            self.lock(op, converged);
            if self.locked_lambdas.len() == count {
                return Ok(Some(self.finish()));
            }
            next = next.tail(converged);
        }
        orthonormalise(&mut next, &self.locked, op.m, &mut self.directions)?;
        // Refined solves for the whole block: its columns are not yet sorted
        // by mode, and every one of them enters the projection.
        let refined = if self.refine { next.y.ncols() } else { 0 };
        self.ritz = rayleigh_ritz(&next, op, refined)?;
        Ok(None)
    }

    /// How many leading active pairs are converged; switches to refined
    /// solves when the plain ones have done what they can.
    fn judge(&mut self, errors: &[f64]) -> Result<usize> {
        let lead = errors[0];
        if lead < 0.5 * self.best {
            (self.best, self.since_best) = (lead, 0);
        } else {
            self.since_best += 1;
        }
        let stalled = self.since_best >= 2;
        if !self.refine {
            let worst = errors.iter().copied().fold(0.0, f64::max);
            if worst <= PLAIN_TOLERANCE || stalled {
                (self.refine, self.best, self.since_best) = (true, f64::INFINITY, 0);
            }
            return Ok(0);
        }
        let mut converged = errors
            .iter()
            .take_while(|&&e| e <= SUBSPACE_TOLERANCE)
            .count();
        if converged == 0 && stalled {
            if self.best > STALL_TOLERANCE {
                return Err(Error::numerical(
                    "subspace iteration",
                    format!(
                        "the residual of mode {} stalled at {:.2e}, above {STALL_TOLERANCE:e}",
                        self.locked_lambdas.len() + 1,
                        self.best
                    ),
                ));
            }
            converged = 1;
        }
        if converged > 0 {
            (self.best, self.since_best) = (f64::INFINITY, 0);
        }
        Ok(converged)
    }

    /// Moves the first `converged` active Ritz pairs to the locked ones.
    fn lock(&mut self, op: &Operator, converged: usize) {
        let new = Block {
            y: self.ritz.x.subcols(0, converged).to_owned(),
            my: self.ritz.mx.subcols(0, converged).to_owned(),
        };
        // Each eigenvalue from its own refined solve, θ = xᵀM A⁻¹Mx / xᵀMx:
        // a Ritz value carries the rounding of the largest θ in its block,
        // ε·θ_max/θ relative, 1e-12 on a mode locked beside much lower ones.
        let z = op.solve(&new.my, converged);
        self.locked_lambdas.extend((0..converged).map(|j| {
            let mx = new.my.col_as_slice(j);
            let dot = |v: &[f64]| v.iter().zip(mx).map(|(a, b)| a * b).sum::<f64>();
            op.sigma + dot(new.y.col_as_slice(j)) / dot(z.col_as_slice(j))
        }));
        self.locked = self.locked.append(&new);
    }

    /// The locked pairs, ascending.
    fn finish(&self) -> Eigenpairs {
        let mut order: Vec<usize> = (0..self.locked_lambdas.len()).collect();
        order.sort_by(|&a, &b| self.locked_lambdas[a].total_cmp(&self.locked_lambdas[b]));
        let x = &self.locked.y;
        Eigenpairs {
            eigenvalues: order.iter().map(|&i| self.locked_lambdas[i]).collect(),
            vectors: Mat::from_fn(x.nrows(), order.len(), |r, c| x[(r, order[c])]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_block_that_lost_rank_is_refilled_and_orthonormal() {
        // Columns 2 and 3 repeat column 0: the block spans two directions.
        let n = 12;
        let mut m = SymBanded::zeros(n, 1);
        for i in 0..n {
            m.add(i, i, 1.0 + i as f64);
            if i + 1 < n {
                m.add(i, i + 1, 0.25);
            }
        }
        let mut directions = Directions(SplitMix64(7));
        let mut y = directions.block(n, 4);
        for j in [2, 3] {
            for i in 0..n {
                y[(i, j)] = y[(i, 0)] * (1.0 + j as f64);
            }
        }
        let mut block = Block::fresh(&m, y);
        orthonormalise(&mut block, &Block::empty(n), &m, &mut directions).unwrap();
        assert_eq!(block.y.ncols(), 4);
        // Orthonormal in M, with M Y following the columns.
        let gram = block.y.transpose() * m.mul_mat(&block.y);
        assert!(distance_from_identity(&gram) < 8.0 * f64::EPSILON * n as f64);
        let my = m.mul_mat(&block.y);
        let drift = (0..n)
            .flat_map(|i| (0..4).map(move |j| (i, j)))
            .map(|(i, j)| (my[(i, j)] - block.my[(i, j)]).abs())
            .fold(0.0, f64::max);
        assert!(drift < 8.0 * f64::EPSILON * n as f64, "{drift:e}");
    }
}
