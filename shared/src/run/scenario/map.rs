//! `[map]`: where the map comes from, validated, and building it.

use crate::geometry::map::{GridMap, Obstacle, Vec2};

use super::raw::{RawMap, RawObstacle};
use super::values::{invalid, positive, Result};

/// Where the map comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum MapSpec {
    /// A PNG or BMP, path relative to the scenario file.
    Image { path: String, resolution: f64 },
    /// Vector obstacles on a `width` x `height` metre map.
    Obstacles {
        width: f64,
        height: f64,
        resolution: f64,
        obstacles: Vec<Obstacle>,
    },
}

fn vec2(a: [f64; 2]) -> Vec2 {
    Vec2::new(a[0], a[1])
}

fn obstacle(o: RawObstacle) -> Obstacle {
    match o {
        RawObstacle::Rect { min, max } => Obstacle::Rect {
            min: vec2(min),
            max: vec2(max),
        },
        RawObstacle::Circle { center, radius } => Obstacle::Circle {
            center: vec2(center),
            radius,
        },
        RawObstacle::Polygon { points } => Obstacle::Polygon {
            points: points.into_iter().map(vec2).collect(),
        },
    }
}

impl MapSpec {
    /// The map's cell size (m).
    pub fn resolution(&self) -> f64 {
        match self {
            MapSpec::Image { resolution, .. } | MapSpec::Obstacles { resolution, .. } => {
                *resolution
            }
        }
    }

    pub(super) fn validate(raw: RawMap, line: Option<usize>) -> Result<Self> {
        let resolution = positive("map.resolution", raw.resolution)?;
        match (raw.image, raw.size) {
            (Some(_), Some(_)) => Err(invalid(
                "map",
                line,
                "give either `image` or `size` (with `obstacles`), not both",
            )),
            (None, None) => Err(invalid("map", line, "needs `image` or `size`")),
            (Some(_), None) if raw.obstacles.is_some() => Err(invalid(
                "map.obstacles",
                line,
                "obstacles go with `size`, not with `image`",
            )),
            (Some(path), None) => Ok(MapSpec::Image { path, resolution }),
            (None, Some([width, height])) => Ok(MapSpec::Obstacles {
                width: positive("map.size[0]", width)?,
                height: positive("map.size[1]", height)?,
                resolution,
                obstacles: raw
                    .obstacles
                    .unwrap_or_default()
                    .into_iter()
                    .map(obstacle)
                    .collect(),
            }),
        }
    }

    /// Build the map: from the image bytes for an image map (the caller reads the file),
    /// by rasterising obstacles otherwise.
    pub fn build(&self, image: Option<&[u8]>) -> Result<GridMap> {
        match (self, image) {
            (MapSpec::Image { resolution, .. }, Some(bytes)) => {
                Ok(GridMap::from_image_bytes(bytes, *resolution)?)
            }
            (MapSpec::Image { path, .. }, None) => Err(invalid(
                "map.image",
                None,
                format!("the image {path:?} was not provided"),
            )),
            (
                MapSpec::Obstacles {
                    width,
                    height,
                    resolution,
                    obstacles,
                },
                _,
            ) => Ok(GridMap::from_obstacles(
                *width,
                *height,
                *resolution,
                obstacles,
            )?),
        }
    }
}
