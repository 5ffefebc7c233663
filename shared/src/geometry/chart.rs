//! Charts: land as GeoJSON polygons in WGS 84 lon/lat, projected onto the map's metric
//! frame by a transverse Mercator centred on the chart's bounding box, and rasterised.
//!
//! **The projection** ([`Georef`]) is a transverse Mercator on the WGS 84 ellipsoid
//! (Poder/Engsager, as PROJ's `tmerc`, from the `proj4rs` crate) whose central meridian
//! and latitude of origin are the centre of the bbox, with scale factor 1 and no false
//! easting or northing. It is derived from the bbox alone, so every ship can compute it
//! without reading the chart. Not UTM: its 0.9996 scale and a grid north up to about 3°
//! off true north would shrink distances by 0.04 % and turn currents, courses and
//! headings. The world frame stays the project's (metres, x east, y north, origin at the
//! map's south-west corner): a point's world position is its easting and northing less
//! those of the south-west corner of the projected bbox's envelope.
//!
//! **Accuracy.** The algorithm is accurate to a few nanometres within thousands of
//! kilometres of the central meridian, far beyond a map's size. What differs from the
//! ground is the projection's scale, `k = 1 + x²/(2R²)` to first order at a distance `x`
//! from the central meridian (`R` the Earth's radius): 1.2 × 10⁻⁶ at 10 km, 1.2 × 10⁻⁴
//! (0.012 %) at 100 km. A bbox whose farthest point lies so far east or west that the
//! scale there exceeds [`MAX_SCALE_ERROR`] is refused. Along the meridians the scale is 1.
//!
//! **Rasterising.** Each feature's rings are clipped to the bbox (widened by
//! [`CLIP_MARGIN_DEG`], so that the clip's own edges fall where the map is land anyway),
//! their edges densified to at most [`DENSIFY_DEG`] of longitude or latitude (RFC 7946
//! edges are straight in lon/lat, not in metres), projected, and filled with the
//! even-odd rule over a polygon's rings (holes: a lake on an island, an island in a lake
//! as a polygon of its own). Cells whose centre lies outside the bbox are land.

use geojson::{Feature, GeoJson, GeometryValue, Position};
use proj4rs::proj::Proj;

use super::map::{GridMap, MapError, Vec2};

/// The Earth's mean radius (m), for the scale bound.
const EARTH_RADIUS: f64 = 6_371_008.8;
/// The longest edge (degrees of longitude or latitude) projected as a straight line.
pub const DENSIFY_DEG: f64 = 0.0005;
/// How far (degrees) beyond the bbox features are clipped.
pub const CLIP_MARGIN_DEG: f64 = 0.01;
/// The most vertices a chart may have inside its bbox once densified: about 320 MB of
/// projected points and crossings at most.
pub const MAX_VERTICES: usize = 10_000_000;
/// The largest scale error `k - 1` accepted at the map's farthest point from the central
/// meridian (0.05 %: about 250 km east or west of it).
pub const MAX_SCALE_ERROR: f64 = 5e-4;

/// A chart that cannot be used, said with the part that is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChartError {
    #[error("bbox: {0}")]
    Bbox(String),
    #[error("not GeoJSON: {0}")]
    Json(String),
    #[error("{what}: {reason}")]
    Feature { what: String, reason: String },
    #[error("lon {lon}, lat {lat}: {reason}")]
    Position { lon: f64, lat: f64, reason: String },
    #[error("projection: {0}")]
    Projection(String),
    #[error(transparent)]
    Map(#[from] MapError),
}

/// A bounding box in WGS 84 degrees, west to east and south to north.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bbox {
    pub west: f64,
    pub south: f64,
    pub east: f64,
    pub north: f64,
}

impl Bbox {
    /// `[lon_min, lat_min, lon_max, lat_max]`, checked: finite, on the globe, west of
    /// east (a box across the antimeridian is refused) and south of north.
    pub fn new([west, south, east, north]: [f64; 4]) -> Result<Self, ChartError> {
        let bad = |s: String| Err(ChartError::Bbox(s));
        if ![west, south, east, north].iter().all(|v| v.is_finite()) {
            return bad(format!(
                "[{west}, {south}, {east}, {north}] must be finite numbers"
            ));
        }
        if !(-180.0..=180.0).contains(&west) || !(-180.0..=180.0).contains(&east) {
            return bad(format!(
                "longitudes {west} and {east} must lie in [-180, 180]"
            ));
        }
        if !(-89.0..=89.0).contains(&south) || !(-89.0..=89.0).contains(&north) {
            return bad(format!(
                "latitudes {south} and {north} must lie in [-89, 89]"
            ));
        }
        if west > east {
            return bad(format!(
                "west {west} is east of east {east}: a bbox across the antimeridian is not \
                 supported; split the chart at 180°"
            ));
        }
        if west == east || south >= north {
            return bad(format!(
                "[{west}, {south}, {east}, {north}] is empty: give [lon_min, lat_min, lon_max, \
                 lat_max] with min < max"
            ));
        }
        Ok(Self {
            west,
            south,
            east,
            north,
        })
    }

    /// Whether (lon, lat) lies inside or on the box.
    pub fn contains(&self, lon: f64, lat: f64) -> bool {
        (self.west..=self.east).contains(&lon) && (self.south..=self.north).contains(&lat)
    }

    fn widened(&self, by: f64) -> [f64; 4] {
        [
            self.west - by,
            self.south - by,
            self.east + by,
            self.north + by,
        ]
    }

    /// The box's boundary, counter-clockwise from the south-west corner, with no edge
    /// longer than [`DENSIFY_DEG`] (at most 4,000 points a side).
    fn ring(&self) -> Vec<(f64, f64)> {
        let corners = [
            (self.west, self.south),
            (self.east, self.south),
            (self.east, self.north),
            (self.west, self.north),
            (self.west, self.south),
        ];
        let mut out = Vec::new();
        for w in corners.windows(2) {
            let span = (w[1].0 - w[0].0).abs().max((w[1].1 - w[0].1).abs());
            let n = ((span / DENSIFY_DEG).ceil() as usize).clamp(1, 4000);
            for k in 0..n {
                let f = k as f64 / n as f64;
                out.push((
                    w[0].0 + (w[1].0 - w[0].0) * f,
                    w[0].1 + (w[1].1 - w[0].1) * f,
                ));
            }
        }
        out.push(corners[0]);
        out
    }
}

/// The projection between WGS 84 lon/lat and a georeferenced map's world frame.
#[derive(Clone)]
pub struct Georef {
    bbox: Bbox,
    tm: Proj,
    geo: Proj,
    /// Easting and northing of the world frame's origin.
    origin: Vec2,
    /// The envelope's width and height (m).
    size: Vec2,
    /// The largest `k - 1` over the map.
    scale_error: f64,
}

impl std::fmt::Debug for Georef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Georef")
            .field("bbox", &self.bbox)
            .field("origin", &self.origin)
            .field("size", &self.size)
            .finish()
    }
}

impl PartialEq for Georef {
    fn eq(&self, other: &Self) -> bool {
        self.bbox == other.bbox
    }
}

impl Georef {
    /// The transverse Mercator centred on `bbox` and the world frame on its envelope.
    pub fn new(bbox: Bbox) -> Result<Self, ChartError> {
        let (lon0, lat0) = (
            (bbox.west + bbox.east) / 2.0,
            (bbox.south + bbox.north) / 2.0,
        );
        let tm = Proj::from_proj_string(&format!(
            "+proj=tmerc +lat_0={lat0} +lon_0={lon0} +k_0=1 +x_0=0 +y_0=0 +ellps=WGS84 \
             +units=m +no_defs"
        ))
        .map_err(|e| ChartError::Projection(e.to_string()))?;
        let geo = Proj::from_proj_string("+proj=longlat +ellps=WGS84 +no_defs")
            .map_err(|e| ChartError::Projection(e.to_string()))?;
        let mut g = Self {
            bbox,
            tm,
            geo,
            origin: Vec2::zeros(),
            size: Vec2::zeros(),
            scale_error: 0.0,
        };
        let (mut lo, mut hi) = (Vec2::repeat(f64::INFINITY), Vec2::repeat(f64::NEG_INFINITY));
        let mut farthest: f64 = 0.0;
        for (lon, lat) in bbox.ring() {
            let p = g.forward(lon, lat)?;
            lo = lo.inf(&p);
            hi = hi.sup(&p);
            farthest = farthest.max(p.x.abs());
        }
        g.origin = lo;
        g.size = hi - lo;
        g.scale_error = farthest * farthest / (2.0 * EARTH_RADIUS * EARTH_RADIUS);
        if g.scale_error > MAX_SCALE_ERROR {
            return Err(ChartError::Bbox(format!(
                "{:.0} km wide: the projection's scale error at its east and west edges would \
                 be {:.3} %, more than the {:.2} % allowed; use a narrower box",
                g.size.x / 1000.0,
                100.0 * g.scale_error,
                100.0 * MAX_SCALE_ERROR
            )));
        }
        Ok(g)
    }

    pub fn bbox(&self) -> Bbox {
        self.bbox
    }

    /// The map's width and height (m): the projected bbox's envelope.
    pub fn size(&self) -> (f64, f64) {
        (self.size.x, self.size.y)
    }

    /// The most vertices a chart may have inside its bbox once densified: about 320 MB of
    /// projected points and crossings at most.
    pub const MAX_VERTICES: usize = 10_000_000;
    /// The largest scale error `k - 1` of the projection over the map.
    pub fn scale_error(&self) -> f64 {
        self.scale_error
    }

    /// Easting and northing of (lon, lat), degrees, anywhere the projection is defined.
    fn forward(&self, lon: f64, lat: f64) -> Result<Vec2, ChartError> {
        let mut p = (lon.to_radians(), lat.to_radians(), 0.0);
        proj4rs::transform::transform(&self.geo, &self.tm, &mut p).map_err(|e| {
            ChartError::Position {
                lon,
                lat,
                reason: format!("cannot be projected ({e})"),
            }
        })?;
        Ok(Vec2::new(p.0, p.1))
    }

    /// The world position (m) of (lon, lat), degrees; refused outside the bbox.
    pub fn to_world(&self, lon: f64, lat: f64) -> Result<Vec2, ChartError> {
        if !(lon.is_finite() && lat.is_finite() && self.bbox.contains(lon, lat)) {
            let b = self.bbox;
            return Err(ChartError::Position {
                lon,
                lat,
                reason: format!(
                    "outside the map's bbox [{}, {}, {}, {}]",
                    b.west, b.south, b.east, b.north
                ),
            });
        }
        Ok(self.forward(lon, lat)? - self.origin)
    }

    /// The world position (m) of (lon, lat), degrees, inside the bbox or not.
    fn to_world_unchecked(&self, lon: f64, lat: f64) -> Result<Vec2, ChartError> {
        Ok(self.forward(lon, lat)? - self.origin)
    }

    /// (lon, lat), degrees, of a world position (m).
    pub fn to_lonlat(&self, p: Vec2) -> Result<(f64, f64), ChartError> {
        let q = p + self.origin;
        let mut t = (q.x, q.y, 0.0);
        proj4rs::transform::transform(&self.tm, &self.geo, &mut t)
            .map_err(|e| ChartError::Projection(format!("({}, {}) m: {e}", p.x, p.y)))?;
        Ok((t.0.to_degrees(), t.1.to_degrees()))
    }

    /// Rows and columns of the map at `resolution` m a cell: the envelope, rounded up.
    pub fn grid(&self, resolution: f64) -> Result<(usize, usize), ChartError> {
        if !(resolution.is_finite() && resolution > 0.0) {
            return Err(MapError::BadResolution(resolution).into());
        }
        let cols = (self.size.x / resolution).ceil().max(1.0);
        let rows = (self.size.y / resolution).ceil().max(1.0);
        if rows * cols > super::map::MAX_CELLS as f64 {
            return Err(MapError::TooLarge {
                rows: rows as usize,
                cols: cols as usize,
                max: super::map::MAX_CELLS,
            }
            .into());
        }
        Ok((rows as usize, cols as usize))
    }
}

/// A polygon in lon/lat: its rings, each closed (first point = last).
type Rings = Vec<Vec<(f64, f64)>>;

/// How a feature is named in errors: its index, and its `id` and `name` if it has them.
fn feature_name(index: Option<usize>, f: Option<&Feature>) -> String {
    let mut s = match index {
        Some(i) => format!("feature {i}"),
        None => "the geometry".to_string(),
    };
    if let Some(f) = f {
        if index.is_none() {
            s = "the feature".to_string();
        }
        if let Some(id) = &f.id {
            let id = match id {
                geojson::feature::Id::String(s) => format!("{s:?}"),
                geojson::feature::Id::Number(n) => n.to_string(),
            };
            s.push_str(&format!(" (id {id})"));
        }
        if let Some(name) = f.property("name").and_then(|v| v.as_str()) {
            s.push_str(&format!(" ({name:?})"));
        }
    }
    s
}

/// The rings of one polygon, checked: at least four positions, closed, finite, on the
/// globe.
fn rings(polygon: &[Vec<Position>], what: &str) -> Result<Rings, ChartError> {
    let bad = |reason: String| ChartError::Feature {
        what: what.to_string(),
        reason,
    };
    if polygon.is_empty() {
        return Err(bad("a polygon with no rings".into()));
    }
    let mut out = Vec::with_capacity(polygon.len());
    for (r, ring) in polygon.iter().enumerate() {
        if ring.len() < 4 {
            return Err(bad(format!(
                "ring {r} has {} positions; a closed ring needs at least 4",
                ring.len()
            )));
        }
        let mut pts = Vec::with_capacity(ring.len());
        for (k, p) in ring.iter().enumerate() {
            let s = p.as_slice();
            if s.len() < 2 {
                return Err(bad(format!(
                    "ring {r}, position {k} has no longitude and latitude"
                )));
            }
            let (lon, lat) = (s[0], s[1]);
            if !(lon.is_finite() && lat.is_finite()) {
                return Err(bad(format!(
                    "ring {r}, position {k} is not a number: [{lon}, {lat}]"
                )));
            }
            if !(-180.0..=180.0).contains(&lon) || !(-90.0..=90.0).contains(&lat) {
                return Err(bad(format!(
                    "ring {r}, position {k} [{lon}, {lat}] is off the globe (lon in [-180, 180], \
                     lat in [-90, 90])"
                )));
            }
            pts.push((lon, lat));
        }
        if pts[0] != pts[pts.len() - 1] {
            return Err(bad(format!(
                "ring {r} is not closed: it starts at [{}, {}] and ends at [{}, {}]",
                pts[0].0,
                pts[0].1,
                pts[pts.len() - 1].0,
                pts[pts.len() - 1].1
            )));
        }
        out.push(pts);
    }
    Ok(out)
}

/// The land polygons of a geometry, checked.
fn polygons(value: &GeometryValue, what: &str) -> Result<Vec<Rings>, ChartError> {
    match value {
        GeometryValue::Polygon { coordinates } => Ok(vec![rings(coordinates, what)?]),
        GeometryValue::MultiPolygon { coordinates } => coordinates
            .iter()
            .enumerate()
            .map(|(i, p)| rings(p, &format!("{what}, polygon {i}")))
            .collect(),
        other => Err(ChartError::Feature {
            what: what.to_string(),
            reason: format!(
                "a {}, not a Polygon or MultiPolygon: a chart holds land areas only",
                other.type_name()
            ),
        }),
    }
}

/// Every land polygon of a chart (a FeatureCollection, a Feature or a single geometry of
/// Polygons and MultiPolygons), checked, keeping those whose extent meets `bbox`
/// widened by [`CLIP_MARGIN_DEG`]; and how many polygons were skipped.
pub fn read_chart(bytes: &[u8], bbox: &Bbox) -> Result<(Vec<Rings>, usize), ChartError> {
    let json: GeoJson =
        serde_json::from_slice(bytes).map_err(|e| ChartError::Json(e.to_string()))?;
    let mut all = Vec::new();
    let feature = |i: Option<usize>, f: &Feature| -> Result<Vec<Rings>, ChartError> {
        let what = feature_name(i, Some(f));
        match &f.geometry {
            Some(g) => polygons(&g.value, &what),
            None => Err(ChartError::Feature {
                what,
                reason: "has no geometry".into(),
            }),
        }
    };
    match &json {
        GeoJson::FeatureCollection(fc) => {
            for (i, f) in fc.features.iter().enumerate() {
                all.extend(feature(Some(i), f)?);
            }
        }
        GeoJson::Feature(f) => all.extend(feature(None, f)?),
        GeoJson::Geometry(g) => all.extend(polygons(&g.value, &feature_name(None, None))?),
    }
    let [w, s, e, n] = bbox.widened(CLIP_MARGIN_DEG);
    let total = all.len();
    all.retain(|p: &Rings| {
        let (mut lo, mut hi) = (
            (f64::INFINITY, f64::INFINITY),
            (f64::NEG_INFINITY, f64::NEG_INFINITY),
        );
        for &(lon, lat) in p.iter().flatten() {
            lo = (lo.0.min(lon), lo.1.min(lat));
            hi = (hi.0.max(lon), hi.1.max(lat));
        }
        hi.0 >= w && lo.0 <= e && hi.1 >= s && lo.1 <= n
    });
    let skipped = total - all.len();
    Ok((all, skipped))
}

/// `ring` (closed) clipped to the rectangle `[w, s, e, n]` (Sutherland-Hodgman, straight
/// edges in lon/lat), closed again; empty when nothing of it is inside.
fn clip(ring: &[(f64, f64)], [w, s, e, n]: [f64; 4]) -> Vec<(f64, f64)> {
    let mut pts: Vec<(f64, f64)> = ring[..ring.len() - 1].to_vec();
    // Each side: whether a point is inside, and where an edge crosses it.
    type Side = (
        fn(&(f64, f64), f64) -> bool,
        fn((f64, f64), (f64, f64), f64) -> (f64, f64),
    );
    let at_x =
        |a: (f64, f64), b: (f64, f64), x: f64| (x, a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0));
    let at_y =
        |a: (f64, f64), b: (f64, f64), y: f64| (a.0 + (b.0 - a.0) * (y - a.1) / (b.1 - a.1), y);
    let sides: [(Side, f64); 4] = [
        ((|p, v| p.0 >= v, at_x), w),
        ((|p, v| p.0 <= v, at_x), e),
        ((|p, v| p.1 >= v, at_y), s),
        ((|p, v| p.1 <= v, at_y), n),
    ];
    for ((inside, cross), v) in sides {
        if pts.is_empty() {
            break;
        }
        let mut out = Vec::with_capacity(pts.len() + 4);
        let mut prev = pts[pts.len() - 1];
        for &p in &pts {
            match (inside(&prev, v), inside(&p, v)) {
                (true, true) => out.push(p),
                (true, false) => out.push(cross(prev, p, v)),
                (false, true) => {
                    out.push(cross(prev, p, v));
                    out.push(p);
                }
                (false, false) => {}
            }
            prev = p;
        }
        pts = out;
    }
    if pts.len() < 3 {
        return Vec::new();
    }
    pts.push(pts[0]);
    pts
}

/// `ring` with no edge longer than [`DENSIFY_DEG`] in lon or lat.
fn densify(ring: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(ring.len());
    for w in ring.windows(2) {
        let (a, b) = (w[0], w[1]);
        let span = (b.0 - a.0).abs().max((b.1 - a.1).abs());
        let k = ((span / DENSIFY_DEG).ceil() as usize).max(1);
        for i in 0..k {
            let f = i as f64 / k as f64;
            out.push((a.0 + (b.0 - a.0) * f, a.1 + (b.1 - a.1) * f));
        }
    }
    if let Some(&last) = ring.last() {
        out.push(last);
    }
    out
}

/// What a chart gave: the map, its projection, and how many of the chart's polygons lay
/// outside the bbox (skipped) or across it (clipped).
#[derive(Debug, Clone)]
pub struct ChartMap {
    pub map: GridMap,
    pub georef: Georef,
    pub polygons: usize,
    pub skipped: usize,
}

/// The map of a chart (GeoJSON bytes) over `bbox` at `resolution` m a cell.
pub fn chart_map(bytes: &[u8], bbox: Bbox, resolution: f64) -> Result<ChartMap, ChartError> {
    let georef = Georef::new(bbox)?;
    let (rows, cols) = georef.grid(resolution)?;
    let (lonlat, skipped) = read_chart(bytes, &bbox)?;
    let window = bbox.widened(CLIP_MARGIN_DEG);
    let project = |ring: &[(f64, f64)]| -> Result<Vec<Vec2>, ChartError> {
        densify(ring)
            .into_iter()
            .map(|(lon, lat)| georef.to_world_unchecked(lon, lat))
            .collect()
    };
    let clipped: Vec<Rings> = lonlat
        .iter()
        .map(|polygon| {
            polygon
                .iter()
                .map(|ring| clip(ring, window))
                .filter(|r| !r.is_empty())
                .collect()
        })
        .collect();
    // Counted before anything is densified: a few long edges could ask for millions.
    let vertices: f64 = clipped
        .iter()
        .flatten()
        .flat_map(|ring| ring.windows(2))
        .map(|w| {
            let span = (w[1].0 - w[0].0).abs().max((w[1].1 - w[0].1).abs());
            (span / DENSIFY_DEG).ceil().max(1.0)
        })
        .sum();
    if vertices > MAX_VERTICES as f64 {
        return Err(ChartError::Feature {
            what: "the chart".into(),
            reason: format!(
                "{vertices:.0} vertices inside the bbox once its edges are densified, more \
                 than the {MAX_VERTICES} allowed: crop or simplify it"
            ),
        });
    }
    let mut world: Vec<Vec<Vec<Vec2>>> = Vec::with_capacity(clipped.len() + 1);
    for polygon in &clipped {
        let rings = polygon
            .iter()
            .map(|ring| project(ring))
            .collect::<Result<Vec<_>, _>>()?;
        if !rings.is_empty() {
            world.push(rings);
        }
    }
    // Outside the bbox is land: the grid's rectangle (a cell wider) with the bbox as its
    // hole.
    let (w, h) = (cols as f64 * resolution, rows as f64 * resolution);
    let r = resolution;
    let frame = vec![
        Vec2::new(-r, -r),
        Vec2::new(w + r, -r),
        Vec2::new(w + r, h + r),
        Vec2::new(-r, h + r),
    ];
    let mut inside = project(&bbox.ring())?;
    inside.pop();
    world.push(vec![frame, inside]);
    let map = GridMap::from_rings(rows, cols, resolution, &world)?;
    Ok(ChartMap {
        map,
        georef,
        polygons: lonlat.len(),
        skipped,
    })
}

#[cfg(test)]
mod tests;
