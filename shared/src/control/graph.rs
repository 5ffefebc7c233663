//! Communication graph: the (n+1)x(n+1) adjacency matrix with followers 1..n and the
//! leader last, its validation, in-neighbour lists and η_i.
//!
//! Convention (thesis, appendix C): `a_ij > 0` means ship i receives ship j's state.

use std::collections::VecDeque;

/// A ship's identifier: followers are 1..=n, the leader is n+1.
pub type ShipId = u32;

/// Why an adjacency matrix is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraphError {
    #[error("adjacency matrix needs at least 2 rows (one follower and the leader), got {0}")]
    TooSmall(usize),
    #[error("adjacency matrix must be square: row {row} has {len} entries, expected {expected}")]
    NotSquare {
        row: usize,
        len: usize,
        expected: usize,
    },
    #[error("adjacency entry a[{row}][{col}] = {value} must be finite and non-negative")]
    Negative { row: usize, col: usize, value: f64 },
    #[error(
        "adjacency diagonal a[{row}][{row}] = {value} must be 0 (a ship does not listen to itself)"
    )]
    SelfLoop { row: usize, value: f64 },
    #[error("the leader's row (row {row}) must be all zero: the leader listens to nobody, but a[{row}][{col}] = {value}")]
    LeaderListens { row: usize, col: usize, value: f64 },
    #[error("follower(s) {ships:?} receive from nobody (η_i = 0): every follower needs at least one in-neighbour")]
    NoInNeighbour { ships: Vec<ShipId> },
    #[error("no directed spanning tree rooted at the leader: follower(s) {ships:?} have no path from the leader (ship {leader})")]
    Unreachable { ships: Vec<ShipId>, leader: ShipId },
}

/// A validated communication graph. Rows and columns are 1-based ship ids in the API.
#[derive(Debug, Clone, PartialEq)]
pub struct Graph {
    n_followers: usize,
    /// For each ship (index id-1), its in-neighbours and weights a_ij > 0, leader included.
    in_links: Vec<Vec<(ShipId, f64)>>,
}

/// The matrix is square (at least 2 x 2), its entries finite and non-negative, its
/// diagonal zero.
fn check_entries(matrix: &[Vec<f64>]) -> Result<(), GraphError> {
    let size = matrix.len();
    if size < 2 {
        return Err(GraphError::TooSmall(size));
    }
    for (r, row) in matrix.iter().enumerate() {
        if row.len() != size {
            return Err(GraphError::NotSquare {
                row: r + 1,
                len: row.len(),
                expected: size,
            });
        }
    }
    for (r, row) in matrix.iter().enumerate() {
        for (c, &v) in row.iter().enumerate() {
            if !(v.is_finite() && v >= 0.0) {
                return Err(GraphError::Negative {
                    row: r + 1,
                    col: c + 1,
                    value: v,
                });
            }
        }
    }
    for (r, row) in matrix.iter().enumerate() {
        if row[r] != 0.0 {
            return Err(GraphError::SelfLoop {
                row: r + 1,
                value: row[r],
            });
        }
    }
    Ok(())
}

/// Ships no path from the leader (the last row) reaches, by breadth-first search along
/// j -> i edges (a_ij > 0).
fn unreachable_from_leader(matrix: &[Vec<f64>]) -> Vec<ShipId> {
    let size = matrix.len();
    let mut reached = vec![false; size];
    reached[size - 1] = true;
    let mut queue = VecDeque::from([size - 1]);
    while let Some(j) = queue.pop_front() {
        for i in 0..size {
            if !reached[i] && matrix[i][j] > 0.0 {
                reached[i] = true;
                queue.push_back(i);
            }
        }
    }
    (0..size)
        .filter(|&i| !reached[i])
        .map(|i| i as ShipId + 1)
        .collect()
}

impl Graph {
    /// Validate a matrix given as rows (followers first, leader last).
    pub fn new(matrix: &[Vec<f64>]) -> Result<Self, GraphError> {
        check_entries(matrix)?;
        let size = matrix.len();
        let leader = size;
        if let Some((c, &v)) = matrix[leader - 1]
            .iter()
            .enumerate()
            .find(|(_, &v)| v != 0.0)
        {
            return Err(GraphError::LeaderListens {
                row: leader,
                col: c + 1,
                value: v,
            });
        }
        let lonely: Vec<ShipId> = (0..leader - 1)
            .filter(|&r| matrix[r].iter().all(|&v| v == 0.0))
            .map(|r| r as ShipId + 1)
            .collect();
        if !lonely.is_empty() {
            return Err(GraphError::NoInNeighbour { ships: lonely });
        }
        let unreachable = unreachable_from_leader(matrix);
        if !unreachable.is_empty() {
            return Err(GraphError::Unreachable {
                ships: unreachable,
                leader: leader as ShipId,
            });
        }
        let in_links = matrix
            .iter()
            .map(|row| {
                row.iter()
                    .enumerate()
                    .filter(|(_, &v)| v > 0.0)
                    .map(|(j, &v)| (j as ShipId + 1, v))
                    .collect()
            })
            .collect();
        Ok(Self {
            n_followers: size - 1,
            in_links,
        })
    }

    /// Number of followers n.
    pub fn followers(&self) -> usize {
        self.n_followers
    }
    /// Number of ships, n + 1.
    pub fn ships(&self) -> usize {
        self.n_followers + 1
    }
    /// The leader's id, n + 1.
    pub fn leader(&self) -> ShipId {
        self.n_followers as ShipId + 1
    }
    /// In-neighbours of `ship` with their weights (empty for the leader).
    pub fn in_links(&self, ship: ShipId) -> &[(ShipId, f64)] {
        &self.in_links[ship as usize - 1]
    }
    /// η_i = Σ_j a_ij over all in-neighbours, leader column included.
    pub fn eta(&self, ship: ShipId) -> f64 {
        self.in_links(ship).iter().map(|(_, a)| a).sum()
    }
    /// Ships that receive `ship`'s state (its out-neighbours).
    pub fn out_links(&self, ship: ShipId) -> Vec<ShipId> {
        (1..=self.ships() as ShipId)
            .filter(|&i| self.in_links(i).iter().any(|(j, _)| *j == ship))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(rows: &[&[f64]]) -> Vec<Vec<f64>> {
        rows.iter().map(|r| r.to_vec()).collect()
    }

    /// Appendix E-1 / figure 4.4.
    fn thesis_chapter4() -> Vec<Vec<f64>> {
        m(&[
            &[0., 0., 1., 0., 1.],
            &[0., 0., 1., 0., 1.],
            &[0., 1., 0., 0., 1.],
            &[1., 0., 0., 0., 1.],
            &[0., 0., 0., 0., 0.],
        ])
    }

    #[test]
    fn thesis_matrix_is_valid_with_eta_two() {
        let g = Graph::new(&thesis_chapter4()).unwrap();
        assert_eq!(g.followers(), 4);
        assert_eq!(g.leader(), 5);
        assert_eq!(g.in_links(1), &[(3, 1.0), (5, 1.0)]);
        assert_eq!(g.in_links(5), &[]);
        for i in 1..=4 {
            assert_eq!(g.eta(i), 2.0);
        }
        assert_eq!(g.out_links(3), vec![1, 2]);
    }

    #[test]
    fn non_square_matrix_is_rejected() {
        let err = Graph::new(&m(&[&[0., 1.], &[0.]])).unwrap_err();
        assert_eq!(
            err,
            GraphError::NotSquare {
                row: 2,
                len: 1,
                expected: 2
            }
        );
        assert_eq!(
            Graph::new(&m(&[&[0.]])).unwrap_err(),
            GraphError::TooSmall(1)
        );
    }

    #[test]
    fn negative_or_nan_entry_is_rejected() {
        let err = Graph::new(&m(&[&[0., -1.], &[0., 0.]])).unwrap_err();
        assert!(matches!(err, GraphError::Negative { row: 1, col: 2, .. }));
        let err = Graph::new(&m(&[&[0., f64::NAN], &[0., 0.]])).unwrap_err();
        assert!(matches!(err, GraphError::Negative { row: 1, col: 2, .. }));
    }

    #[test]
    fn self_loop_is_rejected() {
        let err = Graph::new(&m(&[&[1., 1.], &[0., 0.]])).unwrap_err();
        assert_eq!(err, GraphError::SelfLoop { row: 1, value: 1.0 });
    }

    #[test]
    fn leader_that_listens_is_rejected() {
        let err = Graph::new(&m(&[&[0., 1.], &[1., 0.]])).unwrap_err();
        assert_eq!(
            err,
            GraphError::LeaderListens {
                row: 2,
                col: 1,
                value: 1.0
            }
        );
    }

    #[test]
    fn follower_without_in_neighbour_is_named() {
        let err = Graph::new(&m(&[&[0., 0., 1.], &[0., 0., 0.], &[0., 0., 0.]])).unwrap_err();
        assert_eq!(err, GraphError::NoInNeighbour { ships: vec![2] });
    }

    #[test]
    fn followers_without_path_from_leader_are_all_named() {
        // 1 <- leader; 2 <-> 3 listen only to each other; 4 listens to 3.
        let err = Graph::new(&m(&[
            &[0., 0., 0., 0., 1.],
            &[0., 0., 1., 0., 0.],
            &[0., 1., 0., 0., 0.],
            &[0., 0., 1., 0., 0.],
            &[0., 0., 0., 0., 0.],
        ]))
        .unwrap_err();
        assert_eq!(
            err,
            GraphError::Unreachable {
                ships: vec![2, 3, 4],
                leader: 5
            }
        );
        assert!(err.to_string().contains("[2, 3, 4]"));
    }
}
