//! A current that varies over the map: velocities on a regular grid of points, read from
//! CSV text (`x,y,vx,vy`, one line per point, every point of the lattice exactly once, in
//! any order) and sampled bilinearly, held at the grid's edge beyond it.

use crate::geometry::map::Vec2;

/// Why a current grid cannot be read; `line` is 1-based.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CurrentError {
    #[error("the first line must be the header x,y,vx,vy")]
    Header,
    #[error("line {line}: {message}")]
    Line { line: usize, message: String },
    #[error("{0}")]
    Grid(String),
}

/// Velocities over ground (m/s, world frame) at the points of a regular lattice.
#[derive(Debug, Clone, PartialEq)]
pub struct CurrentGrid {
    /// The south-west point and the spacing in x and y (m).
    origin: Vec2,
    step: Vec2,
    cols: usize,
    rows: usize,
    /// Row-major from the south-west point, x fastest.
    v: Vec<Vec2>,
}

/// The sorted distinct values of `xs`, and their spacing when it is regular.
fn lattice(xs: &mut Vec<f64>, axis: &str) -> Result<f64, CurrentError> {
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    if xs.len() < 2 {
        return Err(CurrentError::Grid(format!(
            "the points need at least two distinct {axis} values"
        )));
    }
    let step = (xs[xs.len() - 1] - xs[0]) / (xs.len() - 1) as f64;
    for (i, &x) in xs.iter().enumerate() {
        let want = xs[0] + i as f64 * step;
        if (x - want).abs() > 1e-6 * step {
            return Err(CurrentError::Grid(format!(
                "the {axis} values are not evenly spaced: {x} where {want} was expected"
            )));
        }
    }
    Ok(step)
}

impl CurrentGrid {
    /// Parse CSV text with the header `x,y,vx,vy`.
    pub fn from_csv(text: &str) -> Result<Self, CurrentError> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        match lines.next() {
            Some((_, h)) if h.trim().replace(' ', "") == "x,y,vx,vy" => {}
            _ => return Err(CurrentError::Header),
        }
        let mut points = Vec::new();
        for (i, l) in lines {
            let bad = |message: String| CurrentError::Line {
                line: i + 1,
                message,
            };
            let f: Vec<&str> = l.split(',').map(str::trim).collect();
            if f.len() != 4 {
                return Err(bad(format!("expected 4 fields, got {}", f.len())));
            }
            let mut v = [0.0; 4];
            for (k, (s, out)) in f.iter().zip(v.iter_mut()).enumerate() {
                *out = s
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| {
                        bad(format!("field {} ({s:?}) is not a finite number", k + 1))
                    })?;
            }
            points.push((i + 1, v));
        }
        let mut xs: Vec<f64> = points.iter().map(|(_, p)| p[0]).collect();
        let mut ys: Vec<f64> = points.iter().map(|(_, p)| p[1]).collect();
        let (dx, dy) = (lattice(&mut xs, "x")?, lattice(&mut ys, "y")?);
        let (cols, rows) = (xs.len(), ys.len());
        if points.len() != cols * rows {
            return Err(CurrentError::Grid(format!(
                "{} points for a lattice of {cols} x {rows}: every point exactly once",
                points.len()
            )));
        }
        let mut v = vec![None; cols * rows];
        for (line, p) in &points {
            let c = ((p[0] - xs[0]) / dx).round() as usize;
            let r = ((p[1] - ys[0]) / dy).round() as usize;
            if v[r * cols + c].replace(Vec2::new(p[2], p[3])).is_some() {
                return Err(CurrentError::Line {
                    line: *line,
                    message: format!("the point ({}, {}) is given twice", p[0], p[1]),
                });
            }
        }
        Ok(Self {
            origin: Vec2::new(xs[0], ys[0]),
            step: Vec2::new(dx, dy),
            cols,
            rows,
            // Every slot is filled: as many points as slots, none twice.
            v: v.into_iter()
                .map(|p| p.unwrap_or_else(Vec2::zeros))
                .collect(),
        })
    }

    /// The current at `p`: bilinear between the four points around it, the edge's value
    /// beyond the grid.
    pub fn at(&self, p: Vec2) -> Vec2 {
        let fx = ((p.x - self.origin.x) / self.step.x).clamp(0.0, (self.cols - 1) as f64);
        let fy = ((p.y - self.origin.y) / self.step.y).clamp(0.0, (self.rows - 1) as f64);
        let (c0, r0) = (fx.floor() as usize, fy.floor() as usize);
        let (c1, r1) = ((c0 + 1).min(self.cols - 1), (r0 + 1).min(self.rows - 1));
        let (tx, ty) = (fx - c0 as f64, fy - r0 as f64);
        let v = |r: usize, c: usize| self.v[r * self.cols + c];
        (v(r0, c0) * (1.0 - tx) + v(r0, c1) * tx) * (1.0 - ty)
            + (v(r1, c0) * (1.0 - tx) + v(r1, c1) * tx) * ty
    }

    /// The fastest current anywhere (m/s).
    pub fn max_speed(&self) -> f64 {
        self.v.iter().map(|v| v.norm()).fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GRID: &str = "x,y,vx,vy\n0,0,0,0\n100,0,0,0.4\n0,50,1,0\n100,50,1,0.4\n";

    #[test]
    fn a_grid_samples_bilinearly_and_holds_its_edge_beyond() {
        let g = CurrentGrid::from_csv(GRID).unwrap();
        assert_eq!(g.at(Vec2::new(0.0, 0.0)), Vec2::zeros());
        assert_eq!(g.at(Vec2::new(100.0, 50.0)), Vec2::new(1.0, 0.4));
        let mid = g.at(Vec2::new(50.0, 25.0));
        assert!((mid - Vec2::new(0.5, 0.2)).norm() < 1e-12, "{mid:?}");
        assert_eq!(g.at(Vec2::new(-500.0, 1e6)), Vec2::new(1.0, 0.0));
        assert!((g.max_speed() - (1.0f64 + 0.16).sqrt()).abs() < 1e-12);
        // Any order of lines, spaces allowed.
        let shuffled = "x, y, vx, vy\n100,50,1,0.4\n0,0,0,0\n0,50,1,0\n100,0,0,0.4\n";
        assert_eq!(CurrentGrid::from_csv(shuffled).unwrap(), g);
    }

    #[test]
    fn bad_grids_are_refused_naming_the_line_or_the_lattice() {
        let err = |t: &str| CurrentGrid::from_csv(t).unwrap_err().to_string();
        assert!(err("a,b\n").contains("header"));
        assert!(err("x,y,vx,vy\n0,0,0\n").contains("line 2"));
        assert!(err("x,y,vx,vy\n0,0,0,nan\n").contains("line 2: field 4"));
        let missing = "x,y,vx,vy\n0,0,0,0\n100,0,0,0\n0,50,0,0\n";
        assert!(err(missing).contains("every point exactly once"));
        let twice = "x,y,vx,vy\n0,0,0,0\n100,0,0,0\n0,50,0,0\n0,0,1,1\n";
        assert!(err(twice).contains("given twice"), "{}", err(twice));
        let uneven = "x,y,vx,vy\n0,0,0,0\n10,0,0,0\n30,0,0,0\n0,5,0,0\n10,5,0,0\n30,5,0,0\n";
        assert!(err(uneven).contains("not evenly spaced"));
        assert!(err("x,y,vx,vy\n0,0,0,0\n0,5,0,0\n").contains("two distinct x"));
    }
}
