//! The hp mesh over a horizon [t0, tf] and its recursive initialisation, section III.A.
//!
//! A mesh is the paper's triple (M, I, N): M intervals, the fraction I of the horizon each
//! one spans (Σ I = 1) and the number N of LGR collocation points in each. Positions are on
//! the normalised horizon s = (t − t0)/(tf − t0) ∈ [0, 1]. The nodes are numbered
//! interval by interval: interval k's j-th collocation point is node `offset(k) + j`, and
//! its (N_k + 1)-th support point (τ = +1) is node `offset(k + 1)`, the first point of the
//! next interval (or the final node, at s = 1). So there are Σ N + 1 nodes.

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::lgr::{LgrError, LgrInterval, MAX_POINTS, MIN_POINTS};

/// Tolerance on |Σ I − 1| accepted by [`Mesh::new`].
pub const FRACTION_SUM_TOLERANCE: f64 = 1e-9;

/// In [`Mesh::shift`], a remainder of the located interval shorter than this fraction of the
/// new horizon is merged into the next interval.
pub const SLIVER_FRACTION: f64 = 1e-3;

/// In [`Mesh::shift`], an old collocation point closer to t_k than this fraction of the old
/// horizon counts as lying at t_k (so it is kept, as τ = −1 of the new first interval).
pub const COINCIDENT_FRACTION: f64 = 1e-9;

/// [`Mesh::locate`] snaps a local τ this close to a support point onto it.
pub const NODE_SNAP: f64 = 4.0 * f64::EPSILON;

/// Errors of mesh construction and of the shift (7)–(9).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("mesh has no intervals")]
    Empty,
    #[error("mesh has {fractions} fractions but {degrees} degrees")]
    LengthMismatch { fractions: usize, degrees: usize },
    #[error("mesh fraction {index} is {value}: must be finite and > 0")]
    BadFraction { index: usize, value: f64 },
    #[error("mesh fractions sum to {sum}, not 1 (tolerance {FRACTION_SUM_TOLERANCE})")]
    FractionSum { sum: f64 },
    #[error("mesh interval {index} has {degree} collocation points, outside [{MIN_POINTS}, {MAX_POINTS}]")]
    DegreeOutOfRange { index: usize, degree: usize },
    #[error("mesh shift: {name} = {value} is not finite")]
    NonFiniteTime { name: &'static str, value: f64 },
    #[error("mesh shift: previous horizon [{start}, {end}] s is empty")]
    EmptyHorizon { start: f64, end: f64 },
    #[error("mesh shift: t_k = {t_k} s outside the previous horizon [{start}, {end}) s")]
    ShiftOutsideHorizon { t_k: f64, start: f64, end: f64 },
    #[error(transparent)]
    Lgr(#[from] LgrError),
}

/// The hp mesh (M, I, N) of section III.A, with its LGR tables cached per distinct degree.
#[derive(Debug, Clone)]
pub struct Mesh {
    /// I: fraction of the horizon per interval (> 0, Σ = 1).
    fractions: Vec<f64>,
    /// N: collocation points per interval.
    degrees: Vec<usize>,
    /// M + 1 interval boundaries on s ∈ [0, 1]: 0, I_1, I_1 + I_2, …, exactly 1.
    bounds: Vec<f64>,
    /// M + 1 node offsets: offset(k) = Σ_{i<k} N_i; the last one is the final node.
    offsets: Vec<usize>,
    /// One LGR table per distinct degree (shared with shifted meshes).
    tables: BTreeMap<usize, Arc<LgrInterval>>,
}

impl PartialEq for Mesh {
    fn eq(&self, other: &Self) -> bool {
        self.fractions == other.fractions && self.degrees == other.degrees
    }
}

impl Mesh {
    /// Mesh from fractions I and degrees N (one per interval).
    ///
    /// Each fraction must be finite and > 0, their sum within [`FRACTION_SUM_TOLERANCE`] of 1
    /// (they are then divided by that sum), and each degree in [1, 40].
    pub fn new(fractions: Vec<f64>, degrees: Vec<usize>) -> Result<Self, MeshError> {
        Self::with_tables(fractions, degrees, BTreeMap::new())
    }

    /// `m` intervals of equal length with `n` collocation points each.
    pub fn uniform(m: usize, n: usize) -> Result<Self, MeshError> {
        Self::new(vec![1.0 / m as f64; m], vec![n; m])
    }

    /// As [`Mesh::new`], reusing already built LGR tables where the degree matches.
    fn with_tables(
        mut fractions: Vec<f64>,
        degrees: Vec<usize>,
        known: BTreeMap<usize, Arc<LgrInterval>>,
    ) -> Result<Self, MeshError> {
        if fractions.is_empty() && degrees.is_empty() {
            return Err(MeshError::Empty);
        }
        if fractions.len() != degrees.len() {
            return Err(MeshError::LengthMismatch {
                fractions: fractions.len(),
                degrees: degrees.len(),
            });
        }
        if let Some((index, &value)) = fractions
            .iter()
            .enumerate()
            .find(|(_, v)| !(v.is_finite() && **v > 0.0))
        {
            return Err(MeshError::BadFraction { index, value });
        }
        let sum: f64 = fractions.iter().sum();
        if (sum - 1.0).abs() > FRACTION_SUM_TOLERANCE {
            return Err(MeshError::FractionSum { sum });
        }
        if let Some((index, &degree)) = degrees
            .iter()
            .enumerate()
            .find(|(_, d)| !(MIN_POINTS..=MAX_POINTS).contains(*d))
        {
            return Err(MeshError::DegreeOutOfRange { index, degree });
        }
        fractions.iter_mut().for_each(|f| *f /= sum);

        let m = fractions.len();
        let mut bounds = Vec::with_capacity(m + 1);
        let mut acc = 0.0;
        bounds.push(0.0);
        for f in &fractions[..m - 1] {
            acc += f;
            bounds.push(acc);
        }
        bounds.push(1.0);
        let mut offsets = Vec::with_capacity(m + 1);
        let mut off = 0;
        offsets.push(0);
        for d in &degrees {
            off += d;
            offsets.push(off);
        }
        let mut tables = BTreeMap::new();
        for &d in &degrees {
            if tables.contains_key(&d) {
                continue;
            }
            let table = match known.get(&d) {
                Some(t) => Arc::clone(t),
                None => Arc::new(LgrInterval::new(d)?),
            };
            tables.insert(d, table);
        }
        Ok(Self {
            fractions,
            degrees,
            bounds,
            offsets,
            tables,
        })
    }

    /// Number of intervals M.
    pub fn interval_count(&self) -> usize {
        self.fractions.len()
    }

    /// The fractions I (Σ = 1).
    pub fn fractions(&self) -> &[f64] {
        &self.fractions
    }

    /// The collocation point counts N.
    pub fn degrees(&self) -> &[usize] {
        &self.degrees
    }

    /// Total number of nodes: Σ N + 1 (all collocation points plus the final point s = 1).
    pub fn node_count(&self) -> usize {
        self.offsets[self.interval_count()] + 1
    }

    /// Number of collocation points Σ N (the rows of the collocated dynamics).
    pub fn collocation_count(&self) -> usize {
        self.offsets[self.interval_count()]
    }

    /// Index of interval k's first node; `offset(M)` is the final node. Panics if k > M.
    pub fn offset(&self, k: usize) -> usize {
        self.offsets[k]
    }

    /// Start and end of interval k on the normalised horizon s ∈ [0, 1]. Panics if k ≥ M.
    pub fn interval_bounds(&self, k: usize) -> (f64, f64) {
        assert!(k < self.interval_count(), "interval {k} out of range");
        (self.bounds[k], self.bounds[k + 1])
    }

    /// The LGR table of interval k. Panics if k ≥ M.
    pub fn lgr(&self, k: usize) -> &LgrInterval {
        &self.tables[&self.degrees[k]]
    }

    /// Normalised position s ∈ [0, 1] of every node: strictly increasing, last = 1.
    pub fn node_positions(&self) -> Vec<f64> {
        let mut s = Vec::with_capacity(self.node_count());
        for k in 0..self.interval_count() {
            let (a, b) = self.interval_bounds(k);
            s.extend(
                self.lgr(k)
                    .points
                    .iter()
                    .map(|&tau| a + 0.5 * (tau + 1.0) * (b - a)),
            );
        }
        s.push(1.0);
        s
    }

    /// Absolute time of every node on the horizon [t0, tf].
    pub fn node_times(&self, t0: f64, tf: f64) -> Vec<f64> {
        self.node_positions()
            .into_iter()
            .map(|s| t0 + s * (tf - t0))
            .collect()
    }

    /// Interval k containing s and the local τ ∈ [−1, 1] there.
    ///
    /// An interior boundary belongs to the interval it starts (τ = −1); s = 1 gives the last
    /// interval with τ = 1. A τ within [`NODE_SNAP`] of a support point is snapped to it, so
    /// that a node position maps back to its node exactly. Outside [0, 1] the first or last
    /// interval is returned with |τ| > 1 (extrapolation).
    pub fn locate(&self, s: f64) -> (usize, f64) {
        let m = self.interval_count();
        let k = self.bounds[1..m].partition_point(|&b| b <= s);
        let (a, b) = (self.bounds[k], self.bounds[k + 1]);
        let tau = 2.0 * (s - a) / (b - a) - 1.0;
        let support = &self.lgr(k).support;
        let i = support.partition_point(|&x| x < tau);
        let near = [i.checked_sub(1), Some(i)]
            .into_iter()
            .flatten()
            .filter_map(|j| support.get(j));
        for &x in near {
            if (tau - x).abs() <= NODE_SNAP {
                return (k, x);
            }
        }
        (k, tau)
    }

    /// Value at s of the piecewise polynomial through `node_values` (one per node): in each
    /// interval the Lagrange polynomial through its N_k + 1 support nodes. Panics if
    /// `node_values.len() != node_count()`.
    pub fn interpolate(&self, node_values: &[f64], s: f64) -> f64 {
        assert_eq!(
            node_values.len(),
            self.node_count(),
            "interpolate: one value per node"
        );
        let (k, tau) = self.locate(s);
        let o = self.offsets[k];
        self.lgr(k)
            .interpolate(&node_values[o..=o + self.degrees[k]], tau)
    }

    /// The recursive mesh initialisation (7)–(9) for the cycle starting at `t_k`, this mesh
    /// having spanned the previous horizon [`t_prev_start`, `t_prev_final`] = [t_{k−1}, t_{f,k−1}].
    ///
    /// 1. (7) Locate interval n containing r = (t_k − t_{k−1})/(t_{f,k−1} − t_{k−1}). The
    ///    paper prints the ratio over t_{f,k−1}, which is the horizon fraction only when
    ///    t_{k−1} = 0; (9) divides by t_{f,k−1} − t_{k−1}, so that is used here.
    /// 2. (8) M_k = M_{k−1} − n + 1: interval n's remainder plus the intervals after it.
    /// 3. (9) I_k(1) = the remainder of interval n over the new horizon t_{f,k−1} − t_k; the
    ///    later fractions rescaled by (t_{f,k−1} − t_{k−1})/(t_{f,k−1} − t_k).
    /// 4. N_k(1) = the number of interval n's collocation points at or after t_k (the point
    ///    at t_k, if any, becomes the new τ = −1, so a t_k on a boundary keeps N; points
    ///    within [`COINCIDENT_FRACTION`] of the old horizon count as at t_k);
    ///    N_k(2:) = N_{k−1}(n+1:).
    ///
    /// Sliver rule: if interval n is not the last one and its remainder is shorter than
    /// [`SLIVER_FRACTION`] of the new horizon or keeps no collocation point, the remainder
    /// is merged into interval n + 1 (which keeps its N); then M_k = M_{k−1} − n. If interval
    /// n is the last one, it is kept with N_k(1) = max(count, 1). Every boundary after t_k
    /// keeps its absolute time.
    ///
    /// This is the paper's rule, [`FirstInterval::PaperCount`]; [`Mesh::shift_with`] takes
    /// the rule for N_k(1).
    pub fn shift(
        &self,
        t_prev_start: f64,
        t_prev_final: f64,
        t_k: f64,
    ) -> Result<ShiftedMesh, MeshError> {
        self.shift_with(t_prev_start, t_prev_final, t_k, FirstInterval::PaperCount)
    }

    /// [`Mesh::shift`] with `first_rule` choosing N_k(1) of an unmerged first interval.
    pub fn shift_with(
        &self,
        t_prev_start: f64,
        t_prev_final: f64,
        t_k: f64,
        first_rule: FirstInterval,
    ) -> Result<ShiftedMesh, MeshError> {
        for (name, value) in [
            ("t_prev_start", t_prev_start),
            ("t_prev_final", t_prev_final),
            ("t_k", t_k),
        ] {
            if !value.is_finite() {
                return Err(MeshError::NonFiniteTime { name, value });
            }
        }
        if t_prev_final <= t_prev_start {
            return Err(MeshError::EmptyHorizon {
                start: t_prev_start,
                end: t_prev_final,
            });
        }
        if !(t_prev_start..t_prev_final).contains(&t_k) {
            return Err(MeshError::ShiftOutsideHorizon {
                t_k,
                start: t_prev_start,
                end: t_prev_final,
            });
        }
        let old_span = t_prev_final - t_prev_start;
        let new_span = t_prev_final - t_k;
        let m_old = self.interval_count();

        // (7): I(1:n−1) ≤ r < I(1:n), 0-based interval index `n`.
        let r = (t_k - t_prev_start) / old_span;
        let n = self.bounds[1..m_old].partition_point(|&b| b <= r);

        // (9): remainder of interval n and rescaled later intervals.
        let first = (old_span * self.bounds[n + 1] + t_prev_start - t_k) / new_span;
        let scale = old_span / new_span;
        let later: Vec<f64> = self.fractions[n + 1..].iter().map(|f| f * scale).collect();

        // Step 3: interval n's collocation points not before t_k (a point within
        // COINCIDENT_FRACTION of the old horizon counts as at t_k).
        let (a, b) = self.interval_bounds(n);
        let cutoff = t_k - COINCIDENT_FRACTION * old_span;
        let kept = self
            .lgr(n)
            .points
            .iter()
            .filter(|&&tau| t_prev_start + old_span * (a + 0.5 * (tau + 1.0) * (b - a)) >= cutoff)
            .count();

        let merge = n + 1 < m_old && (kept == 0 || first < SLIVER_FRACTION);
        let (fractions, degrees, source_intervals) = if merge {
            let mut fr = later;
            fr[0] += first;
            let src: Vec<usize> = (n + 1..m_old).collect();
            (fr, self.degrees[n + 1..].to_vec(), src)
        } else {
            let mut fr = Vec::with_capacity(later.len() + 1);
            fr.push(first);
            fr.extend(later);
            let mut deg = Vec::with_capacity(m_old - n);
            deg.push(match first_rule {
                FirstInterval::PaperCount => kept.max(1),
                FirstInterval::KeepDegree => self.degrees[n],
            });
            deg.extend_from_slice(&self.degrees[n + 1..]);
            (fr, deg, (n..m_old).collect())
        };
        let mesh = Mesh::with_tables(fractions, degrees, self.tables.clone())?;
        let old_positions = mesh
            .node_positions()
            .into_iter()
            .map(|s| (t_k + s * new_span - t_prev_start) / old_span)
            .collect();
        Ok(ShiftedMesh {
            mesh,
            t_start: t_k,
            t_final: t_prev_final,
            located_interval: n,
            merged_sliver: merge,
            source_intervals,
            old_positions,
        })
    }
}

/// N_k(1), the degree of the first interval of a shifted mesh when it is not merged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FirstInterval {
    /// The paper's step 3: the points of interval n at or after t_k. Late in an interval
    /// this leaves one or two points for seconds of flight: under Table 3 such first
    /// intervals (N = 1 over 5-7 s) re-integrate with relative errors of 1e-2 to 1e-1, and
    /// the vehicle, tracking them, is up to 100 m off the plan at the next cycle.
    PaperCount,
    /// Interval n's degree N_{k−1}(n): the old state polynomial restricted to the remainder
    /// is a polynomial of that degree, so the warm start reproduces it exactly, and the
    /// first interval is resolved as finely as before (more finely: it is shorter).
    KeepDegree,
}

/// Result of [`Mesh::shift`]: the new mesh over [t_k, t_{f,k−1}] and its link to the old one.
#[derive(Debug, Clone, PartialEq)]
pub struct ShiftedMesh {
    /// The new mesh (M_k, I_k, N_k).
    pub mesh: Mesh,
    /// Start of the new horizon, t_k (s).
    pub t_start: f64,
    /// End of the new horizon, t_{f,k−1} (s).
    pub t_final: f64,
    /// The old interval n of (7) containing t_k (0-based).
    pub located_interval: usize,
    /// Whether interval n's remainder was a sliver merged into interval n + 1.
    pub merged_sliver: bool,
    /// For each new interval, the old interval whose end boundary and (except an unmerged
    /// first interval) degree it keeps.
    pub source_intervals: Vec<usize>,
    /// Position of every new node on the old normalised horizon (one per new node).
    pub old_positions: Vec<f64>,
}

impl ShiftedMesh {
    /// Initial guess at every new node: the old piecewise polynomial (`old_node_values` on
    /// the mesh this was shifted from) evaluated at the nodes' old positions.
    pub fn resample(&self, old_mesh: &Mesh, old_node_values: &[f64]) -> Vec<f64> {
        self.old_positions
            .iter()
            .map(|&s| old_mesh.interpolate(old_node_values, s))
            .collect()
    }
}
