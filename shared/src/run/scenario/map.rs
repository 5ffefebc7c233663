//! `[map]`: where the map comes from, validated, and building it.

use crate::geometry::chart::{land_map, read_chart, Bbox, Georef, Land};
use crate::geometry::map::{GridMap, Obstacle, Vec2};

use super::raw::{RawMap, RawObstacle, RawPos};
use super::values::{invalid, positive, Result};

/// Where the map comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum MapSpec {
    /// A PNG or BMP, path relative to the scenario file.
    Image { path: String, resolution: f64 },
    /// A GeoJSON chart of land in WGS 84 lon/lat (path relative to the scenario file),
    /// projected and rasterised over `bbox` ([`crate::geometry::chart`]).
    Chart {
        path: String,
        bbox: Bbox,
        resolution: f64,
        /// Vector obstacles in world metres (written in metres or lon/lat), land on top
        /// of the chart's.
        obstacles: Vec<Obstacle>,
    },
    /// Vector obstacles on a `width` x `height` metre map.
    Obstacles {
        width: f64,
        height: f64,
        resolution: f64,
        obstacles: Vec<Obstacle>,
    },
}

/// One corner, centre or vertex of obstacle `i` in world metres: `[x, y]`, or
/// `{ lon, lat }` projected with `geo` (a chart's map only; not for a rectangle's corners,
/// `metres_only`).
fn corner(
    i: usize,
    p: &RawPos,
    line: Option<usize>,
    geo: Option<&Georef>,
    metres_only: bool,
) -> Result<Vec2> {
    let key = format!("map.obstacles[{i}]");
    match *p {
        RawPos::Xy(ref a) if a.len() == 2 => Ok(Vec2::new(a[0], a[1])),
        RawPos::Xy(ref a) => Err(invalid(
            &key,
            line,
            format!("expected one [x, y] pair, got {} numbers {a:?}", a.len()),
        )),
        RawPos::LonLat { .. } if metres_only => Err(invalid(
            &key,
            line,
            "a rect is axis-aligned in metres: write its corners as [x, y], or give a \
             polygon with { lon, lat } points",
        )),
        RawPos::LonLat { lon, lat } => match geo {
            Some(geo) => geo
                .to_world(lon, lat)
                .map_err(|e| invalid(&key, line, e.to_string())),
            None => Err(invalid(
                &key,
                line,
                "{ lon, lat } needs a map from a chart (`map.chart` with `map.bbox`); write \
                 [x, y] in metres",
            )),
        },
    }
}

/// Obstacle `i` in world metres (finite values and shapes are checked when the map is
/// built).
fn obstacle(
    i: usize,
    o: RawObstacle,
    line: Option<usize>,
    geo: Option<&Georef>,
) -> Result<Obstacle> {
    Ok(match o {
        RawObstacle::Rect { min, max } => Obstacle::Rect {
            min: corner(i, &min, line, geo, true)?,
            max: corner(i, &max, line, geo, true)?,
        },
        RawObstacle::Circle { center, radius } => Obstacle::Circle {
            center: corner(i, &center, line, geo, false)?,
            radius,
        },
        RawObstacle::Polygon { points } => Obstacle::Polygon {
            points: (points.iter())
                .map(|p| corner(i, p, line, geo, false))
                .collect::<Result<_>>()?,
        },
    })
}

/// `map.obstacles` in world metres.
fn obstacles(
    raw: Option<Vec<RawObstacle>>,
    line: Option<usize>,
    geo: Option<&Georef>,
) -> Result<Vec<Obstacle>> {
    (raw.unwrap_or_default().into_iter().enumerate())
        .map(|(i, o)| obstacle(i, o, line, geo))
        .collect()
}

impl MapSpec {
    /// The map's cell size (m).
    pub fn resolution(&self) -> f64 {
        match self {
            MapSpec::Image { resolution, .. }
            | MapSpec::Chart { resolution, .. }
            | MapSpec::Obstacles { resolution, .. } => *resolution,
        }
    }

    /// The projection of a chart's map (derived from its bbox alone), `None` for other
    /// maps.
    pub fn georef(&self) -> Option<Georef> {
        match self {
            // Checked when the scenario was validated.
            MapSpec::Chart { bbox, .. } => Georef::new(*bbox).ok(),
            _ => None,
        }
    }

    pub(super) fn validate(raw: RawMap, line: Option<usize>) -> Result<Self> {
        let resolution = positive("map.resolution", raw.resolution)?;
        if let Some(path) = raw.chart {
            let others = [(raw.image.is_some(), "image"), (raw.size.is_some(), "size")];
            if let Some((_, key)) = others.iter().find(|(given, _)| *given) {
                return Err(invalid(
                    "map",
                    line,
                    format!("give either `chart` (with `bbox`) or `{key}`, not both"),
                ));
            }
            let Some(b) = raw.bbox else {
                return Err(invalid(
                    "map.bbox",
                    line,
                    "a chart needs `bbox = [lon_min, lat_min, lon_max, lat_max]`",
                ));
            };
            let bbox = Bbox::new(b).map_err(|e| invalid("map.bbox", line, e.to_string()))?;
            let georef = Georef::new(bbox).map_err(|e| invalid("map.bbox", line, e.to_string()))?;
            georef
                .grid(resolution)
                .map_err(|e| invalid("map", line, e.to_string()))?;
            return Ok(MapSpec::Chart {
                path,
                bbox,
                resolution,
                obstacles: obstacles(raw.obstacles, line, Some(&georef))?,
            });
        }
        if raw.bbox.is_some() {
            return Err(invalid("map.bbox", line, "`bbox` goes with `chart`"));
        }
        match (raw.image, raw.size) {
            (Some(_), Some(_)) => Err(invalid(
                "map",
                line,
                "give either `image` or `size` (with `obstacles`), not both",
            )),
            (None, None) => Err(invalid("map", line, "needs `image`, `chart` or `size`")),
            (Some(_), None) if raw.obstacles.is_some() => Err(invalid(
                "map.obstacles",
                line,
                "obstacles go with `size` or `chart`, not with `image`",
            )),
            (Some(path), None) => Ok(MapSpec::Image { path, resolution }),
            (None, Some([width, height])) => Ok(MapSpec::Obstacles {
                width: positive("map.size[0]", width)?,
                height: positive("map.size[1]", height)?,
                resolution,
                obstacles: obstacles(raw.obstacles, line, None)?,
            }),
        }
    }

    /// Build a chart's map from its `land`, already read (feature by feature, keeping only
    /// what meets the bbox: `coordinator` streams big charts so), and its obstacles.
    pub fn build_from_land(&self, land: &Land) -> Result<GridMap> {
        let MapSpec::Chart {
            bbox,
            resolution,
            obstacles,
            ..
        } = self
        else {
            return Err(invalid("map.chart", None, "the map is not a chart's"));
        };
        let georef = Georef::new(*bbox).map_err(|e| invalid("map.bbox", None, e.to_string()))?;
        Ok(land_map(land, georef, *resolution)
            .map_err(|e| invalid("map.chart", None, e.to_string()))?
            .map
            .with_obstacles(obstacles)?)
    }

    /// Build the map: from the file's bytes for an image or a chart (the caller reads the
    /// file), by rasterising obstacles otherwise.
    pub fn build(&self, file: Option<&[u8]>) -> Result<GridMap> {
        match (self, file) {
            (MapSpec::Chart { bbox, .. }, Some(bytes)) => {
                let land = read_chart(bytes, bbox)
                    .map_err(|e| invalid("map.chart", None, e.to_string()))?;
                self.build_from_land(&land)
            }
            (MapSpec::Chart { path, .. }, None) => Err(invalid(
                "map.chart",
                None,
                format!("the chart {path:?} was not provided"),
            )),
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
