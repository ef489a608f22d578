//! Forward and backward substitution with a supernodal Cholesky factor L (M = L Lᵀ, with a
//! symmetric permutation P: P M Pᵀ = L Lᵀ), for three right-hand sides at once.
//!
//! Each supernode is a set of consecutive columns sharing one row pattern below its diagonal
//! block; its values are a dense column-major block (diagonal block on top, pattern rows below),
//! as faer's supernodal factorisation lays them out. The sweeps stream every block once:
//!
//! - L y = b, supernodes in order: dense lower-triangular solve of the diagonal block, then the
//!   block's contribution Σ_j L_rj y_j accumulated densely and scattered to the pattern rows.
//! - Lᵀ x = y, supernodes in reverse: the pattern rows gathered once, then for each column
//!   x_j = (y_j − Σ_{r>j} L_rj x_r) / L_jj.
//!
//! The three coordinates of a row are interleaved, so each factor entry (stored as `S`, f32 or
//! f64) is loaded once per sweep and used for three f64 multiply-adds; the sweeps are memory
//! bound, so an f32 factor halves their time at the price of rounding L to single precision.

use faer::sparse::linalg::cholesky::supernodal::SymbolicSupernodalCholesky;

/// A scalar type the factor may be stored in for the solves.
pub trait FactorValue: Copy + Into<f64> + Send + Sync {}
impl FactorValue for f32 {}
impl FactorValue for f64 {}

/// A supernodal Cholesky factor with its symbolic structure and fill-reducing permutation.
pub struct SupernodalFactor<S> {
    supernode_begin: Vec<usize>,
    pattern_ptr: Vec<usize>,
    pattern_len: Vec<usize>,
    value_ptr: Vec<usize>,
    rows: Vec<usize>,
    values: Vec<S>,
    /// New position → original row (`None`: identity).
    permutation: Option<Vec<usize>>,
    /// Rows of the tallest supernode block (the work buffer's length).
    tallest_supernode: usize,
    /// The two-thread split of the solve, for factors large enough to profit.
    schedule: Option<Schedule>,
}

impl<S: FactorValue> SupernodalFactor<S> {
    /// Copies faer's supernodal `structure` and the factor's `values` (in its layout).
    pub fn new(
        structure: &SymbolicSupernodalCholesky<usize>,
        values: &[S],
        permutation: Option<Vec<usize>>,
    ) -> Self {
        let count = structure.n_supernodes();
        let mut supernode_begin = structure.supernode_begin().to_vec();
        supernode_begin.push(structure.nrows());
        let pattern_len = structure.nnz_per_super().to_vec();
        let tallest_supernode = (0..count)
            .map(|s| supernode_begin[s + 1] - supernode_begin[s] + pattern_len[s])
            .max()
            .unwrap_or(0);
        let mut factor = Self {
            schedule: None,
            supernode_begin,
            pattern_ptr: structure.col_ptr_for_row_idx()[..count].to_vec(),
            tallest_supernode,
            pattern_len,
            value_ptr: structure.col_ptr_for_val().to_vec(),
            rows: structure.row_idx().to_vec(),
            values: values.to_vec(),
            permutation,
        };
        factor.schedule = Schedule::plan(&factor);
        factor
    }

    /// Stored entries of L.
    pub fn nonzeros(&self) -> usize {
        self.values.len()
    }

    fn supernode(&self, s: usize) -> (usize, usize, &[usize], &[S]) {
        let (start, end) = (self.supernode_begin[s], self.supernode_begin[s + 1]);
        let pattern = &self.rows[self.pattern_ptr[s]..][..self.pattern_len[s]];
        (
            start,
            end,
            pattern,
            &self.values[self.value_ptr[s]..self.value_ptr[s + 1]],
        )
    }

    /// Solves M x = b for one `[x, y, z]` row per unknown.
    pub fn solve(&self, b: &[[f64; 3]]) -> Vec<[f64; 3]> {
        self.solve_scheduled(b, self.schedule.as_ref())
    }

    fn solve_scheduled(&self, b: &[[f64; 3]], schedule: Option<&Schedule>) -> Vec<[f64; 3]> {
        let n = b.len();
        assert_eq!(
            n,
            self.supernode_begin[self.supernode_begin.len() - 1],
            "one right-hand side row per unknown"
        );
        let old_of = |new: usize| self.permutation.as_ref().map_or(new, |p| p[new]);
        let mut x: Vec<Row> = (0..n).map(|i| pad(b[old_of(i)])).collect();
        match schedule {
            Some(schedule) => self.solve_split(schedule, &mut x),
            None => {
                let mut work = vec![[0.0; 4]; self.tallest_supernode];
                sweeps(|kernel| {
                    kernel.forward_all(self, &mut x, &mut work, 0..self.supernode_count())
                });
                sweeps(|kernel| {
                    kernel.backward_all(self, &mut x, &mut work, (0..self.supernode_count()).rev())
                });
            }
        }
        let mut out = vec![[0.0; 3]; n];
        for (new, row) in x.iter().enumerate() {
            out[old_of(new)] = [row[0], row[1], row[2]];
        }
        out
    }

    fn supernode_count(&self) -> usize {
        self.supernode_begin.len() - 1
    }

    /// Both sweeps with the two independent subtree groups of `schedule` on two threads.
    fn solve_split(&self, schedule: &Schedule, x: &mut [Row]) {
        let top_rows = schedule.top_rows.len();
        let shared = SharedRows(x.as_mut_ptr());
        // Forward: each group writes its own rows directly and its updates to top rows into a
        // private buffer; then the top supernodes run after both.
        let run_group = |group: &[usize], updates: &mut Vec<Row>| {
            let mut work = vec![[0.0; 4]; self.tallest_supernode];
            // SAFETY: a group's supernodes write only rows they own (their own columns and rows of
            // descendants' patterns inside the group); top rows go through `updates`.
            let x = unsafe { shared.rows(x_len(self)) };
            sweeps(|kernel| {
                kernel.forward_group(
                    self,
                    x,
                    &mut work,
                    group,
                    &schedule.owner,
                    &schedule.top_index,
                    updates,
                )
            });
        };
        let (mut updates_a, mut updates_b) = (vec![[0.0; 4]; top_rows], vec![[0.0; 4]; top_rows]);
        rayon::join(
            || run_group(&schedule.groups[0], &mut updates_a),
            || run_group(&schedule.groups[1], &mut updates_b),
        );
        for ((&row, a), b) in schedule.top_rows.iter().zip(&updates_a).zip(&updates_b) {
            for k in 0..4 {
                x[row][k] += a[k] + b[k];
            }
        }
        let mut work = vec![[0.0; 4]; self.tallest_supernode];
        sweeps(|kernel| kernel.forward_all(self, x, &mut work, schedule.top.iter().copied()));
        // Backward: the top supernodes first, then the groups, which only read top rows.
        sweeps(|kernel| {
            kernel.backward_all(self, x, &mut work, schedule.top.iter().rev().copied())
        });
        let run_group = |group: &[usize]| {
            let mut work = vec![[0.0; 4]; self.tallest_supernode];
            // SAFETY: a group writes only its own columns' rows and reads rows of its own
            // subtree or the (now final, read-only) top rows.
            let x = unsafe { shared.rows(x_len(self)) };
            sweeps(|kernel| kernel.backward_all(self, x, &mut work, group.iter().rev().copied()));
        };
        rayon::join(
            || run_group(&schedule.groups[0]),
            || run_group(&schedule.groups[1]),
        );
    }
}

fn x_len<S: FactorValue>(factor: &SupernodalFactor<S>) -> usize {
    factor.supernode_begin[factor.supernode_begin.len() - 1]
}

/// A pointer to the solution rows shared by the two threads of a split solve, which touch
/// disjoint rows (see [`SupernodalFactor::solve_split`]).
#[derive(Clone, Copy)]
struct SharedRows(*mut Row);
// SAFETY: only used for disjoint-row access from two threads joined before the data is freed.
unsafe impl Send for SharedRows {}
unsafe impl Sync for SharedRows {}

impl SharedRows {
    /// # Safety
    /// The caller must ensure concurrent users touch disjoint rows and that `len` rows exist.
    #[allow(clippy::mut_from_ref)]
    unsafe fn rows(&self, len: usize) -> &mut [Row] {
        // SAFETY: guaranteed by the caller.
        unsafe { std::slice::from_raw_parts_mut(self.0, len) }
    }
}

/// How a solve is split over two threads: the supernodal elimination tree below a small set of
/// `top` supernodes falls into two groups of independent subtrees of about equal work.
struct Schedule {
    /// Supernodes of each group, ascending (children before parents).
    groups: [Vec<usize>; 2],
    /// The remaining supernodes, ascending.
    top: Vec<usize>,
    /// For every row: 0 if it belongs to a top supernode, else 1 + its group.
    owner: Vec<u8>,
    /// The rows of top supernodes, and each row's index among them.
    top_rows: Vec<usize>,
    top_index: Vec<u32>,
}

/// The supernodal elimination tree: a supernode's parent is the supernode of its first
/// pattern row (rows are sorted); work is counted in stored entries, each read once per sweep.
struct SupernodeTree {
    children: Vec<Vec<usize>>,
    roots: Vec<usize>,
    work: Vec<usize>,
    /// Each supernode's work plus its descendants'.
    subtree: Vec<usize>,
}

impl SupernodeTree {
    fn of<S: FactorValue>(factor: &SupernodalFactor<S>) -> Self {
        let count = factor.supernode_count();
        let mut supernode_of = vec![0usize; x_len(factor)];
        for s in 0..count {
            supernode_of[factor.supernode_begin[s]..factor.supernode_begin[s + 1]].fill(s);
        }
        let work: Vec<usize> = (0..count).map(|s| factor.supernode(s).3.len()).collect();
        let mut tree = Self {
            children: vec![Vec::new(); count],
            roots: Vec::new(),
            subtree: work.clone(),
            work,
        };
        // Children come before parents, so one ascending pass sums every subtree.
        for s in 0..count {
            match factor.supernode(s).2.iter().min() {
                Some(&row) => {
                    let parent = supernode_of[row];
                    tree.children[parent].push(s);
                    tree.subtree[parent] += tree.subtree[s];
                }
                None => tree.roots.push(s),
            }
        }
        tree
    }

    /// `roots` and all their descendants, ascending.
    fn descendants(&self, roots: &[usize]) -> Vec<usize> {
        let mut all = Vec::new();
        let mut stack = roots.to_vec();
        while let Some(s) = stack.pop() {
            all.push(s);
            stack.extend(&self.children[s]);
        }
        all.sort_unstable();
        all
    }

    /// `frontier` dealt greedily, largest subtree first, to the lighter of two groups; with
    /// each group's work.
    fn deal(&self, frontier: &mut [usize]) -> ([Vec<usize>; 2], [usize; 2]) {
        frontier.sort_unstable_by_key(|&s| std::cmp::Reverse(self.subtree[s]));
        let (mut groups, mut work) = ([Vec::new(), Vec::new()], [0usize; 2]);
        for &s in frontier.iter() {
            let lighter = usize::from(work[0] > work[1]);
            groups[lighter].push(s);
            work[lighter] += self.subtree[s];
        }
        (groups, work)
    }
}

impl Schedule {
    /// Splits the supernodal elimination tree when it is large enough to be worth two threads
    /// (on one thread `rayon::join` simply runs both halves in turn) and balanced within 10%,
    /// with at most a quarter of the work left on top; `None` otherwise. The largest subtree
    /// of the frontier is opened until the frontier splits evenly.
    fn plan<S: FactorValue>(factor: &SupernodalFactor<S>) -> Option<Self> {
        if factor.values.len() < 1_000_000 {
            return None;
        }
        let tree = SupernodeTree::of(factor);
        let total: usize = tree.roots.iter().map(|&r| tree.subtree[r]).sum();
        let mut frontier = tree.roots.clone();
        let mut top = Vec::new();
        for _ in 0..64 {
            let (halves, [wa, wb]) = tree.deal(&mut frontier);
            let top_work: usize = top.iter().map(|&s| tree.work[s]).sum();
            if !halves[1].is_empty() && wa.abs_diff(wb) * 10 <= wa.max(wb) && top_work * 4 <= total
            {
                let groups = halves.map(|roots| tree.descendants(&roots));
                return Some(Self::new(factor, groups, top));
            }
            let largest = frontier.remove(0);
            top.push(largest);
            frontier.extend(&tree.children[largest]);
            if frontier.is_empty() {
                return None;
            }
        }
        None
    }

    /// The schedule of two independent `groups` of supernodes and the `top` ones above them.
    fn new<S: FactorValue>(
        factor: &SupernodalFactor<S>,
        groups: [Vec<usize>; 2],
        mut top: Vec<usize>,
    ) -> Self {
        let n = x_len(factor);
        let rows = |s: usize| factor.supernode_begin[s]..factor.supernode_begin[s + 1];
        top.sort_unstable();
        let mut owner = vec![0u8; n];
        for (g, group) in groups.iter().enumerate() {
            for &s in group {
                owner[rows(s)].fill(1 + g as u8);
            }
        }
        let top_rows: Vec<usize> = top.iter().flat_map(|&s| rows(s)).collect();
        let mut top_index = vec![u32::MAX; n];
        for (i, &row) in top_rows.iter().enumerate() {
            top_index[row] = i as u32;
        }
        Self {
            groups,
            top,
            owner,
            top_rows,
            top_index,
        }
    }
}

/// One unknown's three coordinates, padded to four lanes so a row is one SIMD register.
type Row = [f64; 4];

fn pad(r: [f64; 3]) -> Row {
    [r[0], r[1], r[2], 0.0]
}

#[inline(always)]
fn axpy(acc: &mut Row, l: f64, x: &Row) {
    for k in 0..4 {
        acc[k] += l * x[k];
    }
}

/// The substitution kernels; [`sweeps`] runs them compiled for the best instruction set.
struct Kernels;

/// Runs `f` with the kernels compiled for AVX2 where the processor has it (the arithmetic is
/// written lane by lane and vectorised by the compiler), else for the baseline instruction set.
fn sweeps(f: impl FnOnce(&Kernels)) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        #[target_feature(enable = "avx2")]
        unsafe fn with_avx2(f: impl FnOnce(&Kernels)) {
            f(&Kernels)
        }
        // SAFETY: the processor supports AVX2, checked just above.
        unsafe { with_avx2(f) };
        return;
    }
    f(&Kernels)
}

impl Kernels {
    /// L y = b for supernodes `order` (ascending), writing pattern updates straight into `x`.
    #[inline(always)]
    fn forward_all<S: FactorValue>(
        &self,
        factor: &SupernodalFactor<S>,
        x: &mut [Row],
        work: &mut [Row],
        order: impl Iterator<Item = usize>,
    ) {
        for s in order {
            let pattern = self.forward_supernode(factor, x, work, s);
            for (&row, update) in pattern.iter().zip(work.iter()) {
                for k in 0..4 {
                    x[row][k] -= update[k];
                }
            }
        }
    }

    /// L y = b for one group's supernodes: updates of rows owned by top supernodes go to
    /// `top_updates` instead of `x`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn forward_group<S: FactorValue>(
        &self,
        factor: &SupernodalFactor<S>,
        x: &mut [Row],
        work: &mut [Row],
        order: &[usize],
        owner: &[u8],
        top_index: &[u32],
        top_updates: &mut [Row],
    ) {
        for &s in order {
            let pattern = self.forward_supernode(factor, x, work, s);
            for (&row, update) in pattern.iter().zip(work.iter()) {
                let target = if owner[row] == 0 {
                    &mut top_updates[top_index[row] as usize]
                } else {
                    &mut x[row]
                };
                for k in 0..4 {
                    target[k] -= update[k];
                }
            }
        }
    }

    /// Solves supernode `s`'s diagonal block in `x` and leaves its pattern rows' update
    /// (to be subtracted) in `work`; returns the pattern.
    #[inline(always)]
    fn forward_supernode<'a, S: FactorValue>(
        &self,
        factor: &'a SupernodalFactor<S>,
        x: &mut [Row],
        work: &mut [Row],
        s: usize,
    ) -> &'a [usize] {
        let (start, end, pattern, block) = factor.supernode(s);
        let width = end - start;
        let height = width + pattern.len();
        let below = &mut work[..pattern.len()];
        below.fill([0.0; 4]);
        let top = &mut x[start..end];
        for j in 0..width {
            let column = &block[j * height..(j + 1) * height];
            let diagonal: f64 = column[j].into();
            let xj = top[j].map(|v| v / diagonal);
            top[j] = xj;
            for (i, &l) in column[j + 1..width].iter().enumerate() {
                axpy(&mut top[j + 1 + i], -l.into(), &xj);
            }
            for (acc, &l) in below.iter_mut().zip(&column[width..]) {
                axpy(acc, l.into(), &xj);
            }
        }
        pattern
    }

    /// Lᵀ x = y for supernodes `order` (descending).
    #[inline(always)]
    fn backward_all<S: FactorValue>(
        &self,
        factor: &SupernodalFactor<S>,
        x: &mut [Row],
        work: &mut [Row],
        order: impl Iterator<Item = usize>,
    ) {
        for s in order {
            let (start, end, pattern, block) = factor.supernode(s);
            let width = end - start;
            let height = width + pattern.len();
            let below = &mut work[..pattern.len()];
            for (value, &row) in below.iter_mut().zip(pattern) {
                *value = x[row];
            }
            let top = &mut x[start..end];
            for j in (0..width).rev() {
                let column = &block[j * height..(j + 1) * height];
                let mut acc = top[j];
                for (value, &l) in below.iter().zip(&column[width..]) {
                    axpy(&mut acc, -l.into(), value);
                }
                for (i, &l) in column[j + 1..width].iter().enumerate() {
                    let value = top[j + 1 + i];
                    axpy(&mut acc, -l.into(), &value);
                }
                let diagonal: f64 = column[j].into();
                top[j] = acc.map(|v| v / diagonal);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::laplacian::combinatorial;
    use crate::shapes::icosphere;
    use crate::smoothing::{SmoothingOperator, SolvePrecision};

    /// The two-thread split solve gives the same result as the sequential sweeps.
    #[test]
    fn split_solve_matches_sequential_solve() {
        let mesh = icosphere(7);
        let n = mesh.vertex_count();
        let laplacian = combinatorial(n, &mesh.triangles).unwrap();
        let op =
            SmoothingOperator::with_precision(laplacian, 20.0, SolvePrecision::Double).unwrap();
        let factor = op.double_factor().expect("double precision");
        let schedule = factor
            .schedule
            .as_ref()
            .expect("a 164K-vertex factor is split");
        assert!(schedule.groups.iter().all(|g| !g.is_empty()));
        let b: Vec<[f64; 3]> = mesh
            .positions
            .iter()
            .map(|p| [p.x as f64, (p.y * p.z) as f64, 1.0])
            .collect();
        let split = factor.solve(&b);
        let sequential = factor.solve_scheduled(&b, None);
        for (a, b) in split.iter().zip(&sequential) {
            for k in 0..3 {
                assert!(
                    (a[k] - b[k]).abs() <= 1e-12 * b[k].abs().max(1.0),
                    "{a:?} vs {b:?}"
                );
            }
        }
    }
}
