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
//! scale there exceeds [`MAX_SCALE_ERROR`] is refused, and so is one whose grid north
//! would be more than [`MAX_CONVERGENCE_DEG`] off true north at a corner. Along the
//! central meridian the scale is 1 and grid north is true north.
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
/// The most vertices a chart may have inside its bbox once densified (160 MB of projected
/// points).
pub const MAX_VERTICES: usize = 10_000_000;
/// The most crossings of an edge with a row of cells the rasteriser may hold (320 MB): a
/// fine grid under long north-south edges can ask for far more than its vertices.
pub const MAX_CROSSINGS: usize = 20_000_000;
/// The most grid north may differ from true north anywhere on the map (degrees): the
/// meridians' convergence `atan(tan(Δλ) sin φ)` at the bbox's corners, `Δλ` from the
/// central meridian.
pub const MAX_CONVERGENCE_DEG: f64 = 1.0;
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
        if east - west >= 180.0 {
            return bad(format!(
                "[{west}, {south}, {east}, {north}] spans {}° of longitude: a bbox must span \
                 less than 180° (one across the antimeridian is not supported; split the \
                 chart at 180°)",
                east - west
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

    /// The box's boundary, counter-clockwise from the south-west corner, closed, with no
    /// edge longer than [`DENSIFY_DEG`], and a point where each side's projection may be
    /// farthest out (the central meridian on the parallels, the equator on the
    /// meridians), so that the envelope of the samples is the projected box's.
    fn ring(&self) -> Vec<(f64, f64)> {
        let corners = [
            (self.west, self.south),
            (self.east, self.south),
            (self.east, self.north),
            (self.west, self.north),
            (self.west, self.south),
        ];
        let lon0 = (self.west + self.east) / 2.0;
        let mut out = Vec::new();
        for w in corners.windows(2) {
            let (a, b) = (w[0], w[1]);
            let span = (b.0 - a.0).abs().max((b.1 - a.1).abs());
            let n = ((span / DENSIFY_DEG).ceil() as usize).max(1);
            let mut side: Vec<(f64, f64)> = (0..n)
                .map(|k| {
                    let f = k as f64 / n as f64;
                    (a.0 + (b.0 - a.0) * f, a.1 + (b.1 - a.1) * f)
                })
                .collect();
            // Where the side's projection is farthest out, exactly.
            let extreme = if a.1 == b.1 {
                Some((lon0, a.1))
            } else {
                (a.1.min(b.1) < 0.0 && a.1.max(b.1) > 0.0).then_some((a.0, 0.0))
            };
            if let Some(e) = extreme {
                let along = |p: &(f64, f64)| (p.0 - a.0).abs() + (p.1 - a.1).abs();
                let at = side.partition_point(|p| along(p) < along(&e));
                side.insert(at, e);
            }
            out.extend(side);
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
        let half = ((bbox.east - bbox.west) / 2.0).to_radians();
        let steepest = bbox.south.abs().max(bbox.north.abs()).to_radians();
        let convergence = (half.tan() * steepest.sin()).atan().to_degrees();
        if convergence > MAX_CONVERGENCE_DEG {
            return Err(ChartError::Bbox(format!(
                "{:.2}° of longitude wide at latitude {:.1}°: grid north would be {convergence:.2}° \
                 off true north at its corners, more than the {MAX_CONVERGENCE_DEG}° allowed \
                 (it would turn currents, courses and headings); use a narrower box",
                bbox.east - bbox.west,
                bbox.south.abs().max(bbox.north.abs())
            )));
        }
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

    /// The projection's centre, (lon, lat) degrees: the bbox's.
    pub fn centre(&self) -> (f64, f64) {
        let b = self.bbox;
        ((b.west + b.east) / 2.0, (b.south + b.north) / 2.0)
    }

    /// Easting and northing (m) of the world frame's origin, the map's south-west corner,
    /// in the projection of [`Georef::wkt`].
    pub fn origin(&self) -> Vec2 {
        self.origin
    }

    /// The projection as OGC WKT 1 (an ESRI `.prj` file's text): the transverse Mercator
    /// on WGS 84 centred on the bbox, scale 1, no false easting or northing.
    pub fn wkt(&self) -> String {
        let (lon0, lat0) = self.centre();
        format!(
            "PROJCS[\"shoal transverse Mercator {lat0} {lon0}\",GEOGCS[\"GCS_WGS_1984\",\
             DATUM[\"D_WGS_1984\",SPHEROID[\"WGS_1984\",6378137.0,298.257223563]],\
             PRIMEM[\"Greenwich\",0.0],UNIT[\"Degree\",0.0174532925199433]],\
             PROJECTION[\"Transverse_Mercator\"],PARAMETER[\"False_Easting\",0.0],\
             PARAMETER[\"False_Northing\",0.0],PARAMETER[\"Central_Meridian\",{lon0}],\
             PARAMETER[\"Scale_Factor\",1.0],PARAMETER[\"Latitude_Of_Origin\",{lat0}],\
             UNIT[\"Meter\",1.0]]"
        )
    }

    /// The map's width and height (m): the projected bbox's envelope.
    pub fn size(&self) -> (f64, f64) {
        (self.size.x, self.size.y)
    }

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
pub type Rings = Vec<Vec<(f64, f64)>>;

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
        // As the geo-maps land files are: a collection of (multi)polygons.
        GeometryValue::GeometryCollection { geometries } => {
            let mut out = Vec::new();
            for (i, g) in geometries.iter().enumerate() {
                out.extend(polygons(&g.value, &format!("{what}, geometry {i}"))?);
            }
            Ok(out)
        }
        other => Err(ChartError::Feature {
            what: what.to_string(),
            reason: format!(
                "a {}, not a Polygon or MultiPolygon (or a collection of them): a chart holds \
                 land areas only",
                other.type_name()
            ),
        }),
    }
}

/// A chart's land that meets the bbox: each polygon's rings in lon/lat, and which feature
/// it came from (its index in the file, 0 for a lone Feature or geometry).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Land {
    pub polygons: Vec<(usize, Rings)>,
    /// Polygons read whose extent misses the bbox.
    pub skipped: usize,
}

impl Land {
    /// Keep the polygons of feature `index` (named `what` in errors) that meet `bbox`
    /// widened by [`CLIP_MARGIN_DEG`], after checking them all.
    pub fn add(
        &mut self,
        index: usize,
        value: &GeometryValue,
        what: &str,
        bbox: &Bbox,
    ) -> Result<(), ChartError> {
        let [w, s, e, n] = bbox.widened(CLIP_MARGIN_DEG);
        for p in polygons(value, what)? {
            let (mut lo, mut hi) = (
                (f64::INFINITY, f64::INFINITY),
                (f64::NEG_INFINITY, f64::NEG_INFINITY),
            );
            for &(lon, lat) in p.iter().flatten() {
                lo = (lo.0.min(lon), lo.1.min(lat));
                hi = (hi.0.max(lon), hi.1.max(lat));
            }
            if hi.0 >= w && lo.0 <= e && hi.1 >= s && lo.1 <= n {
                self.polygons.push((index, p));
            } else {
                self.skipped += 1;
            }
        }
        Ok(())
    }

    /// Keep the polygons of `feature`, the `index`-th of a collection (`None`: a lone
    /// Feature).
    pub fn add_feature(
        &mut self,
        index: Option<usize>,
        feature: &Feature,
        bbox: &Bbox,
    ) -> Result<(), ChartError> {
        let what = feature_name(index, Some(feature));
        match &feature.geometry {
            Some(g) => self.add(index.unwrap_or(0), &g.value, &what, bbox),
            None => Err(ChartError::Feature {
                what,
                reason: "has no geometry".into(),
            }),
        }
    }

    /// The polygons clipped to `bbox` widened by [`CLIP_MARGIN_DEG`] (rings left with
    /// nothing inside dropped), with their feature's index.
    pub fn clipped(&self, bbox: &Bbox) -> Vec<(usize, Rings)> {
        let window = bbox.widened(CLIP_MARGIN_DEG);
        self.polygons
            .iter()
            .map(|(i, polygon)| {
                let rings: Rings = polygon
                    .iter()
                    .map(|ring| clip(ring, window))
                    .filter(|r| !r.is_empty())
                    .collect();
                (*i, rings)
            })
            .filter(|(_, rings)| !rings.is_empty())
            .collect()
    }
}

/// Every land polygon of a chart (a FeatureCollection, a Feature or a single geometry of
/// Polygons and MultiPolygons) held in memory, checked, keeping those whose extent meets
/// `bbox` widened by [`CLIP_MARGIN_DEG`].
pub fn read_chart(bytes: &[u8], bbox: &Bbox) -> Result<Land, ChartError> {
    let json: GeoJson =
        serde_json::from_slice(bytes).map_err(|e| ChartError::Json(e.to_string()))?;
    let mut land = Land::default();
    match &json {
        GeoJson::FeatureCollection(fc) => {
            for (i, f) in fc.features.iter().enumerate() {
                land.add_feature(Some(i), f, bbox)?;
            }
        }
        GeoJson::Feature(f) => land.add_feature(None, f, bbox)?,
        GeoJson::Geometry(g) => land.add(0, &g.value, &feature_name(None, None), bbox)?,
    }
    Ok(land)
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
    // The grid's size is checked before the chart is read.
    georef.grid(resolution)?;
    let land = read_chart(bytes, &bbox)?;
    land_map(&land, georef, resolution)
}

/// The map of `land` (read from a chart over `georef`'s bbox) at `resolution` m a cell.
pub fn land_map(land: &Land, georef: Georef, resolution: f64) -> Result<ChartMap, ChartError> {
    let bbox = georef.bbox();
    let (rows, cols) = georef.grid(resolution)?;
    let clipped = land.clipped(&bbox);
    // Counted before anything is densified: a few long edges could ask for millions.
    let vertices: f64 = clipped
        .iter()
        .flat_map(|(_, rings)| rings)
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
    let project = |ring: &[(f64, f64)]| -> Result<Vec<Vec2>, ChartError> {
        densify(ring)
            .into_iter()
            .map(|(lon, lat)| georef.to_world_unchecked(lon, lat))
            .collect()
    };
    let mut world: Vec<Vec<Vec<Vec2>>> = Vec::with_capacity(clipped.len() + 1);
    for (_, polygon) in &clipped {
        world.push(
            polygon
                .iter()
                .map(|ring| project(ring))
                .collect::<Result<Vec<_>, _>>()?,
        );
    }
    // Each edge is bucketed into every row it crosses: counted before any is.
    let crossings: f64 = world
        .iter()
        .flatten()
        .flat_map(|ring| ring.windows(2))
        .map(|e| ((e[1].y - e[0].y).abs() / resolution + 1.0).min(rows as f64 + 1.0))
        .sum();
    if crossings > MAX_CROSSINGS as f64 {
        return Err(ChartError::Feature {
            what: "the chart".into(),
            reason: format!(
                "its edges cross rows of cells {crossings:.0} times at {resolution} m a cell, \
                 more than the {MAX_CROSSINGS} allowed: use a coarser resolution or a \
                 simpler chart"
            ),
        });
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
        polygons: land.polygons.len(),
        skipped: land.skipped,
    })
}

#[cfg(test)]
mod tests;
