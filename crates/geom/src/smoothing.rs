//! The Laplacian reparametrisation of Sec. 3.2: M = I + λL, u = M x (Eq. 3), and the
//! preconditioned gradient M⁻¹ ∂L/∂x (Eq. 4) — both through one sparse Cholesky factor.
//!
//! The symbolic analysis (fill-reducing ordering, elimination tree, supernodes) depends only on
//! connectivity and is shared between levels ([`SmoothingOperator::with_lambda`]); the numeric
//! factorisation (faer's supernodal LLᵀ, single-threaded) is redone once per λ.
//!
//! The solve runs twice per optimisation iteration, so it has its own kernel
//! ([`crate::supernodal`]): the three coordinates are solved together, interleaved per row, so
//! each factor entry is read once per triangular sweep and used for three multiply-adds, and the
//! factor is stored for the solves in the precision [`SolvePrecision`] picks.

use std::sync::Arc;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltParams;
use faer::sparse::Triplet;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::{Par, Side, Spec};
use glam::Vec3;

use crate::error::{GeomError, Result};
use crate::laplacian::SparseMatrix;
use crate::supernodal::SupernodalFactor;

/// How the Cholesky factor is stored for the solves (it is always computed in f64).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SolvePrecision {
    /// f64 factor, f64 arithmetic.
    Double,
    /// f32 factor, f64 arithmetic: half the memory traffic of the memory-bound sweeps.
    #[default]
    Mixed,
}
/// M = I + λL with its Cholesky factor; maps between positions x and parameters u = M x.
pub struct SmoothingOperator {
    laplacian: Arc<SparseMatrix>,
    matrix: SparseMatrix,
    lambda: f64,
    symbolic: Arc<SymbolicCholesky<usize>>,
    precision: SolvePrecision,
    factor: Factor,
}

/// The numeric factor in the precision of the solves.
enum Factor {
    Double(SupernodalFactor<f64>),
    Mixed(SupernodalFactor<f32>),
}

impl std::fmt::Debug for SmoothingOperator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SmoothingOperator")
            .field("vertices", &self.matrix.nrows())
            .field("lambda", &self.lambda)
            .field("factor_nonzeros", &self.factor_nonzeros())
            .field("precision", &self.precision)
            .finish()
    }
}

/// M = I + λL, assembled from L's entries (duplicates summed, the diagonal always present).
fn assemble(laplacian: &SparseMatrix, lambda: f64) -> Result<SparseMatrix> {
    let n = laplacian.nrows();
    let mut triplets = Vec::with_capacity(laplacian.compute_nnz() + n);
    triplets.extend((0..n).map(|i| Triplet::new(i, i, 1.0)));
    for j in 0..n {
        let rows = laplacian.symbolic().row_idx_of_col_raw(j);
        let values = laplacian.val_of_col(j);
        triplets.extend(
            rows.iter()
                .zip(values)
                .map(|(&i, &v)| Triplet::new(i, j, lambda * v)),
        );
    }
    SparseMatrix::try_new_from_triplets(n, n, &triplets)
        .map_err(|e| GeomError::Factorization(format!("cannot assemble I + λL: {e:?}")))
}

fn factorize(
    symbolic: &SymbolicCholesky<usize>,
    matrix: &SparseMatrix,
    precision: SolvePrecision,
) -> Result<Factor> {
    let mut factor = vec![0.0; symbolic.len_val()];
    let par = Par::Seq;
    let params: Spec<LltParams, f64> = Default::default();
    let mut buffer = MemBuffer::try_new(symbolic.factorize_numeric_llt_scratch::<f64>(par, params))
        .map_err(|_| {
            GeomError::Factorization("out of memory for the factorisation workspace".into())
        })?;
    symbolic
        .factorize_numeric_llt(
            &mut factor,
            matrix.as_ref(),
            Side::Lower,
            Default::default(),
            par,
            MemStack::new(&mut buffer),
            params,
        )
        .map_err(|e| {
            GeomError::Factorization(format!("I + λL is not positive definite ({e:?})"))
        })?;
    let SymbolicCholeskyRaw::Supernodal(structure) = symbolic.raw() else {
        unreachable!("the symbolic analysis forces the supernodal variant")
    };
    let permutation = symbolic.perm().map(|p| p.arrays().0.to_vec());
    Ok(match precision {
        SolvePrecision::Double => {
            Factor::Double(SupernodalFactor::new(structure, &factor, permutation))
        }
        SolvePrecision::Mixed => {
            let narrow: Vec<f32> = factor.iter().map(|&v| v as f32).collect();
            drop(factor);
            Factor::Mixed(SupernodalFactor::new(structure, &narrow, permutation))
        }
    })
}

impl SmoothingOperator {
    /// Analyses and factors M = I + λL. `laplacian` must be symmetric with both triangles
    /// stored (as [`crate::laplacian`] builds it); `lambda` must be finite and ≥ 0.
    pub fn new(laplacian: SparseMatrix, lambda: f64) -> Result<Self> {
        Self::with_precision(laplacian, lambda, SolvePrecision::default())
    }

    /// Like [`Self::new`], storing the factor for the solves in `precision`.
    pub fn with_precision(
        laplacian: SparseMatrix,
        lambda: f64,
        precision: SolvePrecision,
    ) -> Result<Self> {
        check_lambda(lambda)?;
        let matrix = assemble(&laplacian, lambda)?;
        let symbolic = factorize_symbolic_cholesky(
            matrix.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams {
                supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
                ..Default::default()
            },
        )
        .map_err(|e| GeomError::Factorization(format!("symbolic analysis failed: {e:?}")))?;
        let factor = factorize(&symbolic, &matrix, precision)?;
        Ok(Self {
            laplacian: Arc::new(laplacian),
            matrix,
            lambda,
            symbolic: Arc::new(symbolic),
            precision,
            factor,
        })
    }

    /// The same Laplacian with another λ: reuses the symbolic analysis, redoes the numeric
    /// factorisation only.
    pub fn with_lambda(&self, lambda: f64) -> Result<Self> {
        check_lambda(lambda)?;
        let matrix = assemble(&self.laplacian, lambda)?;
        let factor = factorize(&self.symbolic, &matrix, self.precision)?;
        Ok(Self {
            laplacian: Arc::clone(&self.laplacian),
            matrix,
            lambda,
            symbolic: Arc::clone(&self.symbolic),
            precision: self.precision,
            factor,
        })
    }

    /// λ of this operator.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    /// M = I + λL itself.
    pub fn matrix(&self) -> &SparseMatrix {
        &self.matrix
    }

    /// Number of vertices (rows of M).
    pub fn size(&self) -> usize {
        self.matrix.nrows()
    }

    /// The f64 factor, for the solver's own tests.
    #[cfg(test)]
    pub(crate) fn double_factor(&self) -> Option<&SupernodalFactor<f64>> {
        match &self.factor {
            Factor::Double(f) => Some(f),
            Factor::Mixed(_) => None,
        }
    }

    /// Non-zeros of the Cholesky factor (a measure of fill-in).
    pub fn factor_nonzeros(&self) -> usize {
        match &self.factor {
            Factor::Double(f) => f.nonzeros(),
            Factor::Mixed(f) => f.nonzeros(),
        }
    }

    /// u = M x (Eq. 3), the parameters of positions `x`.
    pub fn to_param(&self, x: &[Vec3]) -> Vec<Vec3> {
        assert_eq!(x.len(), self.size(), "one position per vertex");
        (0..self.size())
            .map(|j| {
                // M is symmetric, so column j holds row j.
                let rows = self.matrix.symbolic().row_idx_of_col_raw(j);
                let values = self.matrix.val_of_col(j);
                let sum = rows
                    .iter()
                    .zip(values)
                    .fold(glam::DVec3::ZERO, |acc, (&i, &m)| acc + m * x[i].as_dvec3());
                sum.as_vec3()
            })
            .collect()
    }

    /// x = M⁻¹ u, the positions of parameters `u`.
    pub fn from_param(&self, u: &[Vec3]) -> Vec<Vec3> {
        self.solve(u)
    }

    /// M⁻¹ g: the gradient ∂L/∂x mapped to the parameter space (Eq. 4; M is symmetric so
    /// (M⁻¹)ᵀ = M⁻¹).
    pub fn gradient_to_param(&self, gradient: &[Vec3]) -> Vec<Vec3> {
        self.solve(gradient)
    }

    /// Solves M X = B for the 3 columns of `b` (one per coordinate).
    pub fn solve(&self, b: &[Vec3]) -> Vec<Vec3> {
        assert_eq!(b.len(), self.size(), "one right-hand side row per vertex");
        let rows: Vec<[f64; 3]> = b.iter().map(|v| v.as_dvec3().to_array()).collect();
        self.solve_rows(&rows)
            .into_iter()
            .map(|r| glam::DVec3::from(r).as_vec3())
            .collect()
    }

    /// Solves M X = B in double precision, one `[x, y, z]` row per vertex.
    pub fn solve_rows(&self, b: &[[f64; 3]]) -> Vec<[f64; 3]> {
        match &self.factor {
            Factor::Double(f) => f.solve(b),
            Factor::Mixed(f) => f.solve(b),
        }
    }
}

fn check_lambda(lambda: f64) -> Result<()> {
    if lambda.is_finite() && lambda >= 0.0 {
        Ok(())
    } else {
        Err(GeomError::InvalidArgument(format!(
            "λ must be finite and non-negative, got {lambda}"
        )))
    }
}

/// M v = v + λ L v for a Laplacian L (CSC, symmetric) without factoring M: the parameters
/// u = M x of Eq. 3 on a mesh that is not being optimised (the previous frame of a sequence).
pub fn smoothing_product(laplacian: &SparseMatrix, lambda: f64, v: &[Vec3]) -> Vec<Vec3> {
    assert_eq!(v.len(), laplacian.ncols(), "one value per vertex");
    (0..v.len())
        .map(|j| {
            // L is symmetric, so column j holds row j.
            let rows = laplacian.symbolic().row_idx_of_col_raw(j);
            let values = laplacian.val_of_col(j);
            let lv = rows
                .iter()
                .zip(values)
                .fold(glam::DVec3::ZERO, |acc, (&i, &l)| acc + l * v[i].as_dvec3());
            (v[j].as_dvec3() + lambda * lv).as_vec3()
        })
        .collect()
}
