//! The hp mesh: construction, node layout, piecewise interpolation and the shift (7)–(9).

use ascent_model::lgr::LgrInterval;
use ascent_model::mesh::{FirstInterval, Mesh, MeshError, ShiftedMesh, SLIVER_FRACTION};

/// A non-uniform mesh: M = 5, I = (0.1, 0.25, 0.3, 0.2, 0.15), N = (4, 6, 3, 8, 5).
fn sample_mesh() -> Mesh {
    Mesh::new(vec![0.1, 0.25, 0.3, 0.2, 0.15], vec![4, 6, 3, 8, 5]).unwrap()
}

/// Previous horizon [t_{k−1}, t_{f,k−1}] (s), with t_{k−1} ≠ 0 to exercise the ratio of (7).
const T_PREV: f64 = 35.0;
const TF_PREV: f64 = 265.0;

fn abs_bounds(mesh: &Mesh, t0: f64, tf: f64) -> Vec<f64> {
    let m = mesh.interval_count();
    let mut v: Vec<f64> = (0..m)
        .map(|k| t0 + mesh.interval_bounds(k).0 * (tf - t0))
        .collect();
    v.push(t0 + mesh.interval_bounds(m - 1).1 * (tf - t0));
    v
}

/// Old collocation points of interval `k` at or after `t` (the rule of step 3).
fn old_points_not_before(mesh: &Mesh, k: usize, t: f64) -> usize {
    let times = mesh.node_times(T_PREV, TF_PREV);
    (0..mesh.degrees()[k])
        .filter(|&j| times[mesh.offset(k) + j] >= t - 1e-9 * (TF_PREV - T_PREV))
        .count()
}

/// Checks common to every shift: Σ I = 1, every new boundary is an old boundary (same
/// absolute time to 1e-12 s) except the first (t_k), and the mapping to old positions.
fn check_shift(old: &Mesh, shifted: &ShiftedMesh, t_k: f64) {
    let new = &shifted.mesh;
    let sum: f64 = new.fractions().iter().sum();
    assert!((sum - 1.0).abs() < 1e-14, "fractions sum to {sum}");
    assert_eq!((shifted.t_start, shifted.t_final), (t_k, TF_PREV));
    let old_b = abs_bounds(old, T_PREV, TF_PREV);
    let new_b = abs_bounds(new, t_k, TF_PREV);
    assert_eq!(new_b[0], t_k);
    let m_new = new.interval_count();
    // New boundary k + 1 is old boundary source_intervals[k] + 1 (the end of that interval).
    for k in 0..m_new {
        let old_end = old_b[shifted.source_intervals[k] + 1];
        assert!(
            (new_b[k + 1] - old_end).abs() <= 1e-12,
            "boundary {}: {} vs {old_end}",
            k + 1,
            new_b[k + 1]
        );
    }
    // Degrees after the first interval are copied.
    for k in 1..m_new {
        assert_eq!(new.degrees()[k], old.degrees()[shifted.source_intervals[k]]);
    }
    assert_eq!(
        shifted.source_intervals.last(),
        Some(&(old.interval_count() - 1))
    );
    // Old positions of the new nodes are the same absolute times.
    let new_times = new.node_times(t_k, TF_PREV);
    assert_eq!(shifted.old_positions.len(), new.node_count());
    for (s_old, t) in shifted.old_positions.iter().zip(&new_times) {
        assert!((T_PREV + s_old * (TF_PREV - T_PREV) - t).abs() <= 1e-12);
    }
}

#[test]
fn mesh_new_accepts_valid_fractions_and_reports_counts() {
    let m = sample_mesh();
    assert_eq!(m.interval_count(), 5);
    assert_eq!(m.degrees(), &[4, 6, 3, 8, 5]);
    assert_eq!(m.node_count(), 4 + 6 + 3 + 8 + 5 + 1);
    assert_eq!(m.collocation_count(), 26);
    assert_eq!(
        (0..=5).map(|k| m.offset(k)).collect::<Vec<_>>(),
        vec![0, 4, 10, 13, 21, 26]
    );
    assert_eq!(m.interval_bounds(0).0, 0.0);
    assert_eq!(m.interval_bounds(4).1, 1.0);
    for k in 0..4 {
        assert_eq!(m.interval_bounds(k).1, m.interval_bounds(k + 1).0);
    }
    assert_eq!(m.lgr(3), &LgrInterval::new(8).unwrap());
}

#[test]
fn mesh_uniform_has_equal_fractions() {
    let m = Mesh::uniform(4, 7).unwrap();
    assert_eq!(m.fractions(), &[0.25; 4]);
    assert_eq!(m.degrees(), &[7; 4]);
    assert_eq!(m.node_count(), 29);
    assert_eq!(Mesh::uniform(0, 5), Err(MeshError::Empty));
    assert_eq!(
        Mesh::uniform(3, 0),
        Err(MeshError::DegreeOutOfRange {
            index: 0,
            degree: 0
        })
    );
}

#[test]
fn mesh_new_rejects_each_invalid_input_with_its_typed_error() {
    assert_eq!(Mesh::new(vec![], vec![]), Err(MeshError::Empty));
    assert_eq!(
        Mesh::new(vec![0.5, 0.5], vec![3]),
        Err(MeshError::LengthMismatch {
            fractions: 2,
            degrees: 1
        })
    );
    assert_eq!(
        Mesh::new(vec![], vec![3]),
        Err(MeshError::LengthMismatch {
            fractions: 0,
            degrees: 1
        })
    );
    assert_eq!(
        Mesh::new(vec![0.5, 0.0, 0.5], vec![3, 3, 3]),
        Err(MeshError::BadFraction {
            index: 1,
            value: 0.0
        })
    );
    assert_eq!(
        Mesh::new(vec![1.5, -0.5], vec![3, 3]),
        Err(MeshError::BadFraction {
            index: 1,
            value: -0.5
        })
    );
    assert!(matches!(
        Mesh::new(vec![0.5, f64::NAN], vec![3, 3]),
        Err(MeshError::BadFraction { index: 1, value }) if value.is_nan()
    ));
    assert!(matches!(
        Mesh::new(vec![f64::INFINITY, 0.5], vec![3, 3]),
        Err(MeshError::BadFraction { index: 0, .. })
    ));
    assert_eq!(
        Mesh::new(vec![0.5, 0.6], vec![3, 3]),
        Err(MeshError::FractionSum { sum: 1.1 })
    );
    assert!(
        Mesh::new(vec![0.5, 0.5 + 5e-10], vec![3, 3]).is_ok(),
        "within 1e-9 is accepted"
    );
    assert!(matches!(
        Mesh::new(vec![0.5, 0.5 + 2e-9], vec![3, 3]),
        Err(MeshError::FractionSum { .. })
    ));
    assert_eq!(
        Mesh::new(vec![0.5, 0.5], vec![3, 41]),
        Err(MeshError::DegreeOutOfRange {
            index: 1,
            degree: 41
        })
    );
    assert_eq!(
        Mesh::new(vec![0.5, 0.5], vec![0, 3]),
        Err(MeshError::DegreeOutOfRange {
            index: 0,
            degree: 0
        })
    );
    // Messages name the offending index.
    let msg = Mesh::new(vec![0.5, 0.5], vec![3, 41])
        .unwrap_err()
        .to_string();
    assert!(msg.contains("interval 1") && msg.contains("41"), "{msg}");
}

#[test]
fn mesh_node_positions_increase_strictly_and_agree_with_offsets() {
    let m = sample_mesh();
    let s = m.node_positions();
    assert_eq!(s.len(), m.node_count());
    assert!(s.windows(2).all(|w| w[0] < w[1]), "not strictly increasing");
    assert_eq!(s[0], 0.0);
    assert_eq!(*s.last().unwrap(), 1.0);
    for k in 0..m.interval_count() {
        let (a, b) = m.interval_bounds(k);
        // The first collocation point (τ = −1) is the interval's start ...
        assert_eq!(s[m.offset(k)], a);
        // ... its (N + 1)-th support point is the next interval's first node (or the last).
        assert_eq!(
            s[m.offset(k) + m.degrees()[k]],
            if k + 1 < m.interval_count() { b } else { 1.0 }
        );
        for (j, &tau) in m.lgr(k).points.iter().enumerate() {
            let sj = s[m.offset(k) + j];
            assert!((sj - (a + 0.5 * (tau + 1.0) * (b - a))).abs() < 1e-15);
            assert_eq!(m.locate(sj).0, k);
        }
    }
    let t = m.node_times(10.0, 110.0);
    assert_eq!((t[0], *t.last().unwrap()), (10.0, 110.0));
}

#[test]
fn mesh_locate_maps_boundaries_to_the_interval_they_start() {
    let m = sample_mesh();
    assert_eq!(m.locate(0.0), (0, -1.0));
    assert_eq!(m.locate(1.0), (4, 1.0));
    let (a, _) = m.interval_bounds(2);
    assert_eq!(m.locate(a), (2, -1.0));
    let (k, tau) = m.locate(0.05);
    assert_eq!(k, 0);
    assert!(tau.abs() < 1e-14);
    for i in 0..=1000 {
        let s = i as f64 / 1000.0;
        let (k, tau) = m.locate(s);
        let (a, b) = m.interval_bounds(k);
        assert!(
            (-1.0..=1.0).contains(&tau) && a <= s && s <= b,
            "s={s}: k={k}, τ={tau}"
        );
    }
}

/// A continuous piecewise polynomial of degree N_k in interval k, written in s.
fn piecewise_poly(m: &Mesh) -> impl Fn(f64) -> f64 + '_ {
    move |s: f64| {
        let mut value = 0.7; // value at the start of interval 0
        for k in 0..m.interval_count() {
            let (a, b) = m.interval_bounds(k);
            let n = m.degrees()[k] as i32;
            // p_k(s) = value(a) + (s − a) q_k(s), deg q_k = N_k − 1, coefficients varying with k.
            let q = |x: f64| {
                (0..n)
                    .map(|i| ((k + 1) as f64 * 0.37 + i as f64).sin() * x.powi(i))
                    .sum::<f64>()
            };
            let p = |x: f64| value + (x - a) * q(x - a) / (b - a);
            if s < b || k + 1 == m.interval_count() {
                return p(s);
            }
            value = p(b);
        }
        unreachable!()
    }
}

#[test]
fn mesh_interpolate_reproduces_piecewise_polynomials_of_degree_n_k() {
    let m = sample_mesh();
    let f = piecewise_poly(&m);
    let values: Vec<f64> = m.node_positions().into_iter().map(&f).collect();
    let mut worst = 0.0_f64;
    for i in 0..=997 {
        let s = i as f64 / 997.0;
        worst = worst.max((m.interpolate(&values, s) - f(s)).abs());
    }
    for (s, v) in m.node_positions().iter().zip(&values) {
        assert_eq!(m.interpolate(&values, *s), *v, "not exact at node s={s}");
    }
    assert!(worst < 1e-13, "worst {worst:e}");
}

#[test]
fn mesh_interpolate_one_degree_too_high_is_not_exact() {
    // Sanity of the previous test: degree N_k + 1 in one interval is not reproduced.
    let m = Mesh::new(vec![0.5, 0.5], vec![3, 3]).unwrap();
    let f = |s: f64| s.powi(4);
    let values: Vec<f64> = m.node_positions().into_iter().map(f).collect();
    let err = (m.interpolate(&values, 0.3) - f(0.3)).abs();
    assert!(err > 1e-6, "{err:e}");
}

#[test]
fn mesh_shift_inside_an_interior_interval_follows_7_8_and_step_3() {
    let old = sample_mesh();
    // r = 0.42 lies in interval 2 (0-based: [0.35, 0.65)).
    let t_k = T_PREV + 0.42 * (TF_PREV - T_PREV);
    let sh = old.shift(T_PREV, TF_PREV, t_k).unwrap();
    check_shift(&old, &sh, t_k);
    assert_eq!(sh.located_interval, 2);
    assert!(!sh.merged_sliver);
    // (8) with the paper's 1-based n = 3: M_k = 5 − 3 + 1 = 3.
    assert_eq!(sh.mesh.interval_count(), 3);
    let kept = old_points_not_before(&old, 2, t_k);
    // Interval 2 (N = 3) has points at s = 0.35, 0.4565, 0.6036: two lie after r = 0.42.
    assert_eq!(kept, 2);
    assert_eq!(sh.mesh.degrees(), &[kept, 8, 5]);
    // (9): I_k(1) = remainder over the new horizon, the others rescaled.
    let span = TF_PREV - t_k;
    let expect = [
        (0.65 - 0.42) * 230.0 / span,
        0.2 * 230.0 / span,
        0.15 * 230.0 / span,
    ];
    for (a, b) in sh.mesh.fractions().iter().zip(expect) {
        assert!((a - b).abs() < 1e-14, "{a} vs {b}");
    }
    assert_eq!(sh.source_intervals, vec![2, 3, 4]);
}

#[test]
fn mesh_shift_inside_the_first_interval_keeps_every_later_interval() {
    let old = sample_mesh();
    for r in [1e-6, 0.03, 0.0999] {
        let t_k = T_PREV + r * (TF_PREV - T_PREV);
        let sh = old.shift(T_PREV, TF_PREV, t_k).unwrap();
        check_shift(&old, &sh, t_k);
        assert_eq!(sh.located_interval, 0);
        let kept = old_points_not_before(&old, 0, t_k);
        let remainder = (0.1 - r) * 230.0 / (TF_PREV - t_k);
        if kept == 0 || remainder < SLIVER_FRACTION {
            assert!(sh.merged_sliver, "r={r}");
            assert_eq!(sh.mesh.degrees(), &[6, 3, 8, 5]);
        } else {
            assert!(!sh.merged_sliver, "r={r}");
            assert_eq!(sh.mesh.interval_count(), 5);
            assert_eq!(sh.mesh.degrees(), &[kept, 6, 3, 8, 5]);
        }
    }
    // r = 1e-6 is just after the first node (τ = −1): 3 of 4 points remain.
    let sh = old.shift(T_PREV, TF_PREV, T_PREV + 1e-6 * 230.0).unwrap();
    assert_eq!(sh.mesh.degrees()[0], 3);
}

#[test]
fn mesh_shift_at_the_horizon_start_is_the_identity() {
    let old = sample_mesh();
    let sh = old.shift(T_PREV, TF_PREV, T_PREV).unwrap();
    check_shift(&old, &sh, T_PREV);
    assert_eq!(sh.mesh.degrees(), old.degrees());
    for (a, b) in sh.mesh.fractions().iter().zip(old.fractions()) {
        assert!((a - b).abs() < 1e-15);
    }
}

#[test]
fn mesh_shift_on_an_interval_boundary_drops_the_intervals_before_it() {
    let old = sample_mesh();
    for k in 1..old.interval_count() {
        let t_k = T_PREV + old.interval_bounds(k).0 * (TF_PREV - T_PREV);
        let sh = old.shift(T_PREV, TF_PREV, t_k).unwrap();
        check_shift(&old, &sh, t_k);
        // Whether (7) lands on k (exact) or on the sliver k − 1 (rounding), the result is the
        // old intervals k.. unchanged.
        assert_eq!(sh.mesh.degrees(), &old.degrees()[k..], "boundary {k}");
        assert_eq!(sh.mesh.interval_count(), old.interval_count() - k);
        assert_eq!(
            sh.source_intervals,
            (k..old.interval_count()).collect::<Vec<_>>()
        );
    }
}

#[test]
fn mesh_shift_in_the_last_interval_leaves_one_interval() {
    let old = sample_mesh();
    for r in [0.86, 0.9, 0.999, 1.0 - 1e-12] {
        let t_k = T_PREV + r * (TF_PREV - T_PREV);
        let sh = old.shift(T_PREV, TF_PREV, t_k).unwrap();
        check_shift(&old, &sh, t_k);
        assert_eq!(sh.located_interval, 4);
        assert!(!sh.merged_sliver);
        assert_eq!(sh.mesh.fractions(), &[1.0]);
        let kept = old_points_not_before(&old, 4, t_k);
        assert_eq!(sh.mesh.degrees(), &[kept.max(1)]);
    }
}

#[test]
fn mesh_shift_merges_a_sliver_or_pointless_remainder_into_the_next_interval() {
    let old = sample_mesh();
    // Remainder of interval 1 ([0.1, 0.35)) shorter than 1e-3 of the new horizon.
    let r = 0.35 - 1e-5;
    let t_k = T_PREV + r * (TF_PREV - T_PREV);
    let sh = old.shift(T_PREV, TF_PREV, t_k).unwrap();
    check_shift(&old, &sh, t_k);
    assert_eq!(sh.located_interval, 1);
    assert!(sh.merged_sliver);
    assert_eq!(sh.mesh.degrees(), &[3, 8, 5]);
    assert_eq!(sh.source_intervals, vec![2, 3, 4]);
    // After the last collocation point of interval 1 but with a remainder ≫ the sliver.
    let s = old.node_positions();
    let last_point = s[old.offset(1) + 5];
    let r = 0.5 * (last_point + 0.35);
    assert!((0.35 - r) * 230.0 / (TF_PREV - T_PREV - r * 230.0) > SLIVER_FRACTION);
    let t_k = T_PREV + r * (TF_PREV - T_PREV);
    let sh = old.shift(T_PREV, TF_PREV, t_k).unwrap();
    check_shift(&old, &sh, t_k);
    assert!(sh.merged_sliver);
    assert_eq!(sh.mesh.degrees(), &[3, 8, 5]);
}

#[test]
fn mesh_shift_rejects_times_outside_the_previous_horizon_and_non_finite_inputs() {
    let m = sample_mesh();
    assert!(matches!(
        m.shift(T_PREV, TF_PREV, T_PREV - 1e-9),
        Err(MeshError::ShiftOutsideHorizon { .. })
    ));
    assert!(matches!(
        m.shift(T_PREV, TF_PREV, TF_PREV),
        Err(MeshError::ShiftOutsideHorizon { .. })
    ));
    assert!(matches!(
        m.shift(T_PREV, TF_PREV, TF_PREV + 3.0),
        Err(MeshError::ShiftOutsideHorizon { .. })
    ));
    assert!(matches!(
        m.shift(T_PREV, T_PREV, T_PREV),
        Err(MeshError::EmptyHorizon { .. })
    ));
    assert!(matches!(
        m.shift(TF_PREV, T_PREV, 100.0),
        Err(MeshError::EmptyHorizon { .. })
    ));
    assert!(matches!(
        m.shift(f64::NAN, TF_PREV, 100.0),
        Err(MeshError::NonFiniteTime {
            name: "t_prev_start",
            ..
        })
    ));
    assert!(matches!(
        m.shift(T_PREV, f64::INFINITY, 100.0),
        Err(MeshError::NonFiniteTime {
            name: "t_prev_final",
            ..
        })
    ));
    assert!(matches!(
        m.shift(T_PREV, TF_PREV, f64::NAN),
        Err(MeshError::NonFiniteTime { name: "t_k", .. })
    ));
}

#[test]
fn mesh_shift_reuses_the_cached_lgr_tables() {
    let old = sample_mesh();
    let sh = old.shift(T_PREV, TF_PREV, T_PREV + 0.5 * 230.0).unwrap();
    // Interval 1 of the new mesh is old interval 3 (N = 8): the same table, not a copy.
    assert!(std::ptr::eq(sh.mesh.lgr(1), old.lgr(3)));
    // Within one mesh, equal degrees share one table.
    let m = Mesh::uniform(3, 6).unwrap();
    assert!(std::ptr::eq(m.lgr(0), m.lgr(2)));
}

#[test]
fn mesh_shift_resample_reproduces_the_old_solution_at_the_new_nodes() {
    let old = sample_mesh();
    let f = piecewise_poly(&old);
    let old_values: Vec<f64> = old.node_positions().into_iter().map(&f).collect();
    let t_k = T_PREV + 0.42 * (TF_PREV - T_PREV);
    let sh = old.shift(T_PREV, TF_PREV, t_k).unwrap();
    let guess = sh.resample(&old, &old_values);
    assert_eq!(guess.len(), sh.mesh.node_count());
    for (g, s_old) in guess.iter().zip(&sh.old_positions) {
        assert!((g - f(*s_old)).abs() < 1e-13);
    }
}

#[test]
fn a_shift_that_keeps_the_degree_carries_the_old_polynomial_over_the_remainder_exactly() {
    let old = sample_mesh();
    let f = piecewise_poly(&old);
    let old_values: Vec<f64> = old.node_positions().into_iter().map(&f).collect();
    // r = 0.42 lies in interval 2 (N = 3), of whose points two lie after r.
    let t_k = T_PREV + 0.42 * (TF_PREV - T_PREV);
    let (old_span, new_span) = (TF_PREV - T_PREV, TF_PREV - t_k);
    // Largest gap, over the new first interval, between the new mesh's interpolant of the
    // resampled values and the old polynomial.
    let gap = |rule| {
        let sh = old.shift_with(T_PREV, TF_PREV, t_k, rule).unwrap();
        let guess = sh.resample(&old, &old_values);
        let (a, b) = sh.mesh.interval_bounds(0);
        (0..=50)
            .map(|i| a + (b - a) * i as f64 / 50.0)
            .map(|s| {
                let s_old = (t_k + s * new_span - T_PREV) / old_span;
                (sh.mesh.interpolate(&guess, s) - f(s_old)).abs()
            })
            .fold(0.0, f64::max)
    };
    let keep = old
        .shift_with(T_PREV, TF_PREV, t_k, FirstInterval::KeepDegree)
        .unwrap();
    assert_eq!(keep.mesh.degrees(), &[3, 8, 5]);
    assert_eq!(
        old.shift(T_PREV, TF_PREV, t_k).unwrap().mesh.degrees(),
        &[2, 8, 5]
    );
    let (g_keep, g_paper) = (
        gap(FirstInterval::KeepDegree),
        gap(FirstInterval::PaperCount),
    );
    assert!(g_keep < 1e-12, "keeping N = 3: {g_keep:e}");
    assert!(
        g_paper > 1e-4,
        "the paper's N = 2 cannot carry a cubic: {g_paper:e}"
    );
    // Every later interval, and the horizon's bookkeeping, are the paper's.
    check_shift(&old, &keep, t_k);
}

#[test]
fn mesh_shift_repeated_every_5_s_keeps_sum_and_boundaries_until_the_last_interval() {
    // Receding horizon: each cycle shifts the previous mesh by T_r = 5 s.
    let mut mesh = Mesh::new(vec![0.1, 0.2, 0.3, 0.25, 0.15], vec![5, 8, 10, 8, 6]).unwrap();
    let original = abs_bounds(&mesh, 0.0, 300.0);
    let (mut t_prev, tf) = (0.0, 300.0);
    while t_prev + 5.0 < tf {
        let t_k = t_prev + 5.0;
        let sh = mesh.shift(t_prev, tf, t_k).unwrap();
        let sum: f64 = sh.mesh.fractions().iter().sum();
        assert!((sum - 1.0).abs() < 1e-14, "t_k={t_k}: Σ I = {sum}");
        let b = abs_bounds(&sh.mesh, t_k, tf);
        for inner in &b[1..] {
            assert!(
                original.iter().any(|o| (o - inner).abs() <= 1e-12),
                "t_k={t_k}: boundary {inner} is not an original boundary"
            );
        }
        assert!(sh.mesh.degrees().iter().all(|&n| n >= 1));
        mesh = sh.mesh;
        t_prev = t_k;
    }
    assert_eq!(mesh.interval_count(), 1);
}
