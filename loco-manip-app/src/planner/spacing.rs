//! Keeping the robots' footprints apart (`planner.robot_spacing`, beyond the paper).
//!
//! The paper's planner chooses each contact coordinate `d_i` on its own; nothing stops two
//! robots on adjacent faces from both sliding toward the corner they share, where their bodies
//! overlap (in the full-fidelity simulation they then shove each other and the pushes they were
//! sent to make are not delivered), or two robots on one face from crowding each other.
//!
//! Each robot stands facing its face's inward normal `n_i` with its centre at
//! `c_i = r_io + d_i t_i - l_i n_i` (body frame) and a footprint of length `L_i` (along `n_i`) by
//! width `W_i` (along `t_i`). For two robots on the same face or on adjacent faces the two
//! rectangles share their axes, and they are disjoint when the gap along one of the axes
//! `e in {t_i, n_i}` is non-negative:
//!
//! ```text
//! gap_e = s_e (c_i - c_j) . e - (ext_i(e) + ext_j(e)),   ext_k(e) = |e . n_k| L_k / 2 + |e . t_k| W_k / 2,
//! ```
//!
//! with the sign `s_e` the robots have at the centres of their contact ranges. The constraint is
//! the sum of the gaps along the axes on which `d` moves the robots apart, minus a margin:
//! `h = sum_e gap_e - margin >= 0`. A non-negative sum makes at least one gap non-negative,
//! so it is a linear (conservative) inner approximation of "the footprints do not overlap":
//! two robots may each move part of the way toward their shared corner, or one all the way
//! while the other keeps away. Robots on opposite faces cannot meet (the object is between
//! them) and get no row; neither does a pair that stays apart over its whole contact ranges.

use ocp_core::{ConstraintFn, Scalar, StageContext};

use crate::robots::ContactSite;

/// One pair's constraint `h = c + a_i d_i + a_j d_j >= 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpacingRow {
    /// First robot.
    pub i: usize,
    /// Second robot.
    pub j: usize,
    /// Coefficient of `d_i`.
    pub a_i: f64,
    /// Coefficient of `d_j`.
    pub a_j: f64,
    /// Constant term.
    pub c: f64,
}

impl SpacingRow {
    /// The row's value at contact coordinates `d_i`, `d_j`.
    pub fn value(&self, d_i: f64, d_j: f64) -> f64 {
        self.c + self.a_i * d_i + self.a_j * d_j
    }
}

/// The robot-spacing constraints of a team, as a planner stage constraint on the contact
/// coordinates (states `6 + i`).
#[derive(Debug, Clone)]
pub struct RobotSpacing {
    nx: usize,
    nu: usize,
    rows: Vec<SpacingRow>,
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

impl RobotSpacing {
    /// The rows for robots at `sites` with footprints `[length, width]` (m) and contact ranges
    /// `d_range`, keeping `margin_m` between footprints; `nx`, `nu` are the planner's sizes.
    pub fn new(
        sites: &[ContactSite],
        footprints: &[[f64; 2]],
        d_range: &[[f64; 2]],
        margin_m: f64,
        nx: usize,
        nu: usize,
    ) -> Self {
        let mut rows = Vec::new();
        for i in 0..sites.len() {
            for j in (i + 1)..sites.len() {
                if let Some(row) = pair_row(i, j, sites, footprints, d_range, margin_m) {
                    rows.push(row);
                }
            }
        }
        Self { nx, nu, rows }
    }

    /// The pairs' rows.
    pub fn rows(&self) -> &[SpacingRow] {
        &self.rows
    }
}

/// The row of robots `i` and `j`, or `None` when they cannot meet.
fn pair_row(
    i: usize,
    j: usize,
    sites: &[ContactSite],
    footprints: &[[f64; 2]],
    d_range: &[[f64; 2]],
    margin_m: f64,
) -> Option<SpacingRow> {
    let (si, sj) = (&sites[i], &sites[j]);
    let alignment = dot(si.normal, sj.normal);
    if alignment < -0.5 {
        // Opposite faces: the object is between them.
        return None;
    }
    if alignment.abs() > 1e-6 && (alignment - 1.0).abs() > 1e-6 {
        // Faces neither parallel nor perpendicular (not a box): no shared axes.
        return None;
    }
    let ext = |site: &ContactSite, fp: [f64; 2], e: [f64; 2]| {
        dot(e, site.normal).abs() * 0.5 * fp[0] + dot(e, site.tangent).abs() * 0.5 * fp[1]
    };
    // Centre at d = 0 (`r_io - l n`).
    let base = |s: &ContactSite| {
        [
            s.origin[0] - s.standoff * s.normal[0],
            s.origin[1] - s.standoff * s.normal[1],
        ]
    };
    let (bi, bj) = (base(si), base(sj));
    let mid = |r: [f64; 2]| 0.5 * (r[0] + r[1]);
    let (mi, mj) = (mid(d_range[i]), mid(d_range[j]));
    let (mut a_i, mut a_j, mut c) = (0.0, 0.0, -margin_m);
    for e in [si.tangent, si.normal] {
        let (ti, tj) = (dot(si.tangent, e), dot(sj.tangent, e));
        if ti.abs() < 1e-9 && tj.abs() < 1e-9 {
            // The contact coordinates do not move the robots along this axis.
            continue;
        }
        let rel0 = dot(bi, e) - dot(bj, e);
        let rel_mid = rel0 + ti * mi - tj * mj;
        let s = if rel_mid >= 0.0 { 1.0 } else { -1.0 };
        a_i += s * ti;
        a_j -= s * tj;
        c += s * rel0 - (ext(si, footprints[i], e) + ext(sj, footprints[j], e));
    }
    let row = SpacingRow { i, j, a_i, a_j, c };
    // Smallest value over the contact-range box (a linear function: at a corner).
    let lo = |a: f64, r: [f64; 2]| if a >= 0.0 { a * r[0] } else { a * r[1] };
    let least = c + lo(a_i, d_range[i]) + lo(a_j, d_range[j]);
    (least < 0.0).then_some(row)
}

impl ConstraintFn for RobotSpacing {
    fn nx(&self) -> usize {
        self.nx
    }
    fn nu(&self) -> usize {
        self.nu
    }
    fn nh(&self) -> usize {
        self.rows.len()
    }
    fn constraint<D: Scalar>(&self, _ctx: &StageContext, x: &[D], _u: &[D], h: &mut [D]) {
        for (hk, r) in h.iter_mut().zip(&self.rows) {
            *hk = x[6 + r.i] * r.a_i + x[6 + r.j] * r.a_j + r.c;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The hardware scenario's pair: an A1 on `-x` and an Aliengo on `-y` of a 0.5 m box.
    fn corner_pair() -> (Vec<ContactSite>, Vec<[f64; 2]>, Vec<[f64; 2]>) {
        let sites = vec![
            ContactSite {
                normal: [1.0, 0.0],
                tangent: [0.0, 1.0],
                origin: [-0.25, 0.0],
                standoff: 0.27,
            },
            ContactSite {
                normal: [0.0, 1.0],
                tangent: [-1.0, 0.0],
                origin: [0.0, -0.25],
                standoff: 0.35,
            },
        ];
        (
            sites,
            vec![[0.50, 0.30], [0.65, 0.31]],
            vec![[-0.2, 0.2], [-0.2, 0.2]],
        )
    }

    /// Whether two robots' footprint rectangles (axis-aligned here) overlap, computed directly.
    fn overlap(sites: &[ContactSite], fp: &[[f64; 2]], d: [f64; 2]) -> bool {
        let rect = |k: usize| {
            let s = &sites[k];
            let c = [
                s.origin[0] + d[k] * s.tangent[0] - s.standoff * s.normal[0],
                s.origin[1] + d[k] * s.tangent[1] - s.standoff * s.normal[1],
            ];
            let hx = (s.normal[0].abs() * fp[k][0] + s.tangent[0].abs() * fp[k][1]) / 2.0;
            let hy = (s.normal[1].abs() * fp[k][0] + s.tangent[1].abs() * fp[k][1]) / 2.0;
            (c, [hx, hy])
        };
        let ((c0, h0), (c1, h1)) = (rect(0), rect(1));
        (c0[0] - c1[0]).abs() < h0[0] + h1[0] && (c0[1] - c1[1]).abs() < h0[1] + h1[1]
    }

    #[test]
    fn a_non_negative_row_means_the_footprints_do_not_overlap() {
        let (sites, fp, range) = corner_pair();
        let spacing = RobotSpacing::new(&sites, &fp, &range, 0.0, 8, 4);
        assert_eq!(spacing.rows().len(), 1);
        let row = spacing.rows()[0];
        let mut overlapping = 0;
        let mut admitted = 0;
        for a in 0..=40 {
            for b in 0..=40 {
                let d = [-0.2 + 0.01 * a as f64, -0.2 + 0.01 * b as f64];
                let h = row.value(d[0], d[1]);
                let hit = overlap(&sites, &fp, d);
                overlapping += hit as usize;
                if h >= 0.0 {
                    admitted += 1;
                    assert!(!hit, "h = {h} admits overlapping robots at d = {d:?}");
                }
            }
        }
        // The grid has both overlapping placements (both robots at the shared corner) and
        // placements the row admits.
        assert!(overlapping > 0 && admitted > 0, "{overlapping} {admitted}");
        // At the centres of the faces the robots stand apart, with room to spare.
        assert!(row.value(0.0, 0.0) > 0.1);
        // Both at the shared corner (A1 toward -y, the Aliengo toward -x): violated.
        assert!(row.value(-0.2, 0.2) < 0.0 && overlap(&sites, &fp, [-0.2, 0.2]));
    }

    #[test]
    fn opposite_faces_and_distant_pairs_get_no_row() {
        let (mut sites, fp, range) = corner_pair();
        sites[1] = ContactSite {
            normal: [-1.0, 0.0],
            tangent: [0.0, -1.0],
            origin: [0.25, 0.0],
            standoff: 0.35,
        };
        assert!(RobotSpacing::new(&sites, &fp, &range, 0.05, 8, 4)
            .rows()
            .is_empty());
        // Two robots on one face whose ranges keep them apart.
        let (mut sites, fp, _) = corner_pair();
        sites[1] = ContactSite {
            origin: [-0.25, 0.8],
            ..sites[0]
        };
        let far = vec![[-0.1, 0.1], [-0.1, 0.1]];
        assert!(RobotSpacing::new(&sites, &fp, &far, 0.05, 8, 4)
            .rows()
            .is_empty());
        // Closer together on that face they get a row that keeps their widths apart.
        sites[1].origin = [-0.25, 0.2];
        let s = RobotSpacing::new(&sites, &fp, &far, 0.0, 8, 4);
        let row = s.rows()[0];
        // Centres 0.2 + d_j - d_i apart, widths 0.30 and 0.31.
        assert!(
            (row.value(0.0, 0.0) - (0.2 - 0.305)).abs() < 1e-12,
            "{row:?}"
        );
        assert!((row.value(-0.1, 0.1) - (0.4 - 0.305)).abs() < 1e-12);
    }
}
