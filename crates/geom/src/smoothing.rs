//! The Laplacian reparametrisation of Sec. 3.2: M = I + λL, u = M x (Eq. 3), and the
//! preconditioned gradient M⁻¹ ∂L/∂x (Eq. 4) — both through one sparse Cholesky factor.
//!
//! The symbolic analysis (AMD fill-reducing ordering, elimination tree, supernodes) depends only
//! on connectivity and is shared between levels ([`SmoothingOperator::with_lambda`]); the
//! numeric factorisation is redone once per λ. Factorisation and solves run single-threaded
//! (`Par::Seq`): faer's global parallelism made 3-column solves several times slower.

use std::sync::Arc;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltParams;
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky, SymmetricOrdering,
};
use faer::sparse::Triplet;
use faer::{Conj, Mat, MatMut, Par, Side, Spec};
use glam::Vec3;

use crate::error::{GeomError, Result};
use crate::laplacian::SparseMatrix;

/// M = I + λL with its Cholesky factor; maps between positions x and parameters u = M x.
pub struct SmoothingOperator {
    laplacian: Arc<SparseMatrix>,
    matrix: SparseMatrix,
    lambda: f64,
    symbolic: Arc<SymbolicCholesky<usize>>,
    factor: Vec<f64>,
}

impl std::fmt::Debug for SmoothingOperator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SmoothingOperator")
            .field("vertices", &self.matrix.nrows())
            .field("lambda", &self.lambda)
            .field("factor_nonzeros", &self.factor.len())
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
        triplets.extend(rows.iter().zip(values).map(|(&i, &v)| Triplet::new(i, j, lambda * v)));
    }
    SparseMatrix::try_new_from_triplets(n, n, &triplets)
        .map_err(|e| GeomError::Factorization(format!("cannot assemble I + λL: {e:?}")))
}

fn factorize(symbolic: &SymbolicCholesky<usize>, matrix: &SparseMatrix) -> Result<Vec<f64>> {
    let mut factor = vec![0.0; symbolic.len_val()];
    let par = Par::Seq;
    let params: Spec<LltParams, f64> = Default::default();
    let mut buffer = MemBuffer::try_new(symbolic.factorize_numeric_llt_scratch::<f64>(par, params))
        .map_err(|_| GeomError::Factorization("out of memory for the factorisation workspace".into()))?;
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
        .map_err(|e| GeomError::Factorization(format!("I + λL is not positive definite ({e:?})")))?;
    Ok(factor)
}

impl SmoothingOperator {
    /// Analyses and factors M = I + λL. `laplacian` must be symmetric with both triangles
    /// stored (as [`crate::laplacian`] builds it); `lambda` must be finite and ≥ 0.
    pub fn new(laplacian: SparseMatrix, lambda: f64) -> Result<Self> {
        check_lambda(lambda)?;
        let matrix = assemble(&laplacian, lambda)?;
        let symbolic = factorize_symbolic_cholesky(
            matrix.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| GeomError::Factorization(format!("symbolic analysis failed: {e:?}")))?;
        let factor = factorize(&symbolic, &matrix)?;
        Ok(Self {
            laplacian: Arc::new(laplacian),
            matrix,
            lambda,
            symbolic: Arc::new(symbolic),
            factor,
        })
    }

    /// The same Laplacian with another λ: reuses the symbolic analysis, redoes the numeric
    /// factorisation only.
    pub fn with_lambda(&self, lambda: f64) -> Result<Self> {
        check_lambda(lambda)?;
        let matrix = assemble(&self.laplacian, lambda)?;
        let factor = factorize(&self.symbolic, &matrix)?;
        Ok(Self {
            laplacian: Arc::clone(&self.laplacian),
            matrix,
            lambda,
            symbolic: Arc::clone(&self.symbolic),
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

    /// Non-zeros of the Cholesky factor (a measure of fill-in).
    pub fn factor_nonzeros(&self) -> usize {
        self.factor.len()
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
        let mut rhs = Mat::<f64>::from_fn(b.len(), 3, |i, k| b[i][k] as f64);
        self.solve_in_place(rhs.as_mut());
        (0..b.len())
            .map(|i| Vec3::new(rhs[(i, 0)] as f32, rhs[(i, 1)] as f32, rhs[(i, 2)] as f32))
            .collect()
    }

    /// Solves M X = B in place for any number of columns.
    pub fn solve_in_place(&self, rhs: MatMut<'_, f64>) {
        let par = Par::Seq;
        let mut buffer = MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(rhs.ncols(), par));
        LltRef::<'_, usize, f64>::new(&self.symbolic, &self.factor).solve_in_place_with_conj(
            Conj::No,
            rhs,
            par,
            MemStack::new(&mut buffer),
        );
    }
}

fn check_lambda(lambda: f64) -> Result<()> {
    if lambda.is_finite() && lambda >= 0.0 {
        Ok(())
    } else {
        Err(GeomError::InvalidArgument(format!("λ must be finite and non-negative, got {lambda}")))
    }
}
