//! The chart's projection against Karney's geodesics, and its rasteriser against a map
//! drawn in metres.

use super::*;
use geographiclib_rs::{Geodesic, InverseGeodesic};

/// A small xorshift for reproducible points.
struct Draw(u64);
impl Draw {
    fn unit(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Boxes about 20 km across in both hemispheres and on both sides of Greenwich.
fn boxes() -> Vec<Bbox> {
    [
        [10.30, 63.38, 10.70, 63.56],     // Trondheim, 20 km x 20 km
        [-70.80, -33.10, -70.58, -32.92], // Valparaíso
        [174.70, -36.92, 174.92, -36.74], // Auckland
        [-0.12, 51.40, 0.17, 51.58],      // across Greenwich
        [103.70, 1.20, 103.90, 1.38],     // Singapore, near the equator
    ]
    .into_iter()
    .map(|b| Bbox::new(b).unwrap())
    .collect()
}

#[test]
fn lon_lat_to_metres_and_back_is_within_a_millimetre_over_the_map() {
    let mut d = Draw(0x9e37_79b9_7f4a_7c15);
    for b in boxes() {
        let g = Georef::new(b).unwrap();
        let mut worst: f64 = 0.0;
        for _ in 0..2000 {
            let lon = b.west + (b.east - b.west) * d.unit();
            let lat = b.south + (b.north - b.south) * d.unit();
            let p = g.to_world(lon, lat).unwrap();
            let (lon2, lat2) = g.to_lonlat(p).unwrap();
            let back = g.to_world(lon2, lat2).unwrap();
            let metres = Geodesic::wgs84().inverse(lat, lon, lat2, lon2);
            let m: f64 = metres;
            worst = worst.max(m).max((back - p).norm());
        }
        eprintln!("{b:?}: worst round trip {:.2e} m", worst);
        assert!(worst < 1e-3, "{b:?}: {worst} m");
    }
}

#[test]
fn distances_on_the_map_are_within_five_hundredths_of_a_percent_of_the_geodesic() {
    let mut d = Draw(0x2545_f491_4f6c_dd1d);
    let geod = Geodesic::wgs84();
    for b in boxes() {
        let g = Georef::new(b).unwrap();
        let mut worst: f64 = 0.0;
        for _ in 0..2000 {
            let mut pick = || {
                (
                    b.west + (b.east - b.west) * d.unit(),
                    b.south + (b.north - b.south) * d.unit(),
                )
            };
            let (a, c) = (pick(), pick());
            let s: f64 = geod.inverse(a.1, a.0, c.1, c.0);
            if s < 100.0 {
                continue;
            }
            let m = (g.to_world(a.0, a.1).unwrap() - g.to_world(c.0, c.1).unwrap()).norm();
            worst = worst.max((m - s).abs() / s);
        }
        eprintln!(
            "{b:?}: {:.1} km x {:.1} km, worst distance error {:.2e} (scale bound {:.2e})",
            g.size().0 / 1000.0,
            g.size().1 / 1000.0,
            worst,
            g.scale_error()
        );
        assert!(g.size().0 > 10_000.0 && g.size().1 > 10_000.0);
        assert!(
            worst < 5e-4 && worst <= g.scale_error() * 1.01 + 1e-9,
            "{b:?}: {worst}"
        );
    }
}

#[test]
fn north_on_the_map_is_true_north_at_the_centre_and_east_is_east() {
    let b = boxes()[0];
    let g = Georef::new(b).unwrap();
    let (lon0, lat0) = ((b.west + b.east) / 2.0, (b.south + b.north) / 2.0);
    let c = g.to_world(lon0, lat0).unwrap();
    let n = g.to_world(lon0, lat0 + 0.01).unwrap() - c;
    let e = g.to_world(lon0 + 0.01, lat0).unwrap() - c;
    assert!(n.x.abs() < 1e-6 * n.norm() && n.y > 0.0, "{n:?}");
    assert!(e.y.abs() < 1e-3 * e.norm() && e.x > 0.0, "{e:?}");
}

#[test]
fn bad_boxes_are_refused_with_the_reason() {
    let err = |b: [f64; 4]| Bbox::new(b).unwrap_err().to_string();
    assert!(err([179.5, 10.0, -179.5, 11.0]).contains("antimeridian"));
    assert!(err([10.0, 63.0, 10.0, 63.5]).contains("empty"));
    assert!(err([10.0, 63.5, 10.5, 63.0]).contains("empty"));
    assert!(err([f64::NAN, 63.0, 10.5, 63.5]).contains("finite"));
    assert!(err([10.0, 63.0, 190.0, 63.5]).contains("[-180, 180]"));
    assert!(err([10.0, 63.0, 11.0, 89.5]).contains("[-89, 89]"));
    assert!(err([-180.0, 88.5, 180.0, 89.0]).contains("less than 180"));
    let wide = Georef::new(Bbox::new([0.0, 0.0, 8.0, 1.0]).unwrap()).unwrap_err();
    assert!(wide.to_string().contains("scale error"), "{wide}");
    // Narrow enough for the scale, not for grid north: 9.4° off at 80.5° N.
    let turned = Georef::new(Bbox::new([0.0, 80.0, 19.0, 80.5]).unwrap()).unwrap_err();
    assert!(turned.to_string().contains("off true north"), "{turned}");
    assert!(Georef::new(Bbox::new([0.0, 80.0, 0.3, 80.5]).unwrap()).is_ok());
}

/// The envelope is the projected box's exactly: the west and east edges' farthest points
/// (on the equator for a box across it) are on the map, not a micrometre off it.
#[test]
fn the_map_covers_the_projected_bbox_to_its_farthest_points() {
    let b = Bbox::new([-1.0, -0.0007, 1.0, 0.0007]).unwrap();
    let g = Georef::new(b).unwrap();
    let (w, h) = g.size();
    for (lon, lat) in [
        (-1.0, 0.0),
        (1.0, 0.0),
        (0.0, -0.0007),
        (0.0, 0.0007),
        (-1.0, 0.0007),
    ] {
        let p = g.to_world(lon, lat).unwrap();
        assert!(
            p.x >= 0.0 && p.y >= 0.0 && p.x <= w && p.y <= h,
            "{lon}, {lat}: {p:?} of {w} x {h}"
        );
    }
}

/// A small chart whose edges run north and south across a fine grid many times asks for
/// crossings far beyond its vertices: refused before they are made, not out of memory.
#[test]
fn a_chart_whose_edges_would_cross_too_many_rows_is_refused() {
    let teeth = 400;
    let mut pts = Vec::new();
    for k in 0..teeth {
        let lon = 10.0 + 0.0015 * k as f64 / teeth as f64;
        pts.push(format!("[{lon},{}]", if k % 2 == 0 { 60.0 } else { 60.08 }));
    }
    pts.push(pts[0].clone());
    let chart = format!(
        r#"{{"type":"Polygon","coordinates":[[{}]]}}"#,
        pts.join(",")
    );
    let b = Bbox::new([10.0, 60.0, 10.0015, 60.08]).unwrap();
    let e = chart_map(chart.as_bytes(), b, 0.1).unwrap_err().to_string();
    assert!(
        e.contains("cross rows of cells") && e.contains("coarser"),
        "{e}"
    );
    assert!(chart_map(chart.as_bytes(), b, 5.0).is_ok());
}

fn square(lon: f64, lat: f64, half: f64) -> String {
    format!(
        "[[{a},{b}],[{c},{b}],[{c},{d}],[{a},{d}],[{a},{b}]]",
        a = lon - half,
        b = lat - half,
        c = lon + half,
        d = lat + half
    )
}

fn feature(props: &str, geometry: &str) -> String {
    format!(r#"{{"type":"Feature","properties":{{{props}}},"geometry":{geometry}}}"#)
}

fn collection(features: &[String]) -> Vec<u8> {
    format!(
        r#"{{"type":"FeatureCollection","features":[{}]}}"#,
        features.join(",")
    )
    .into_bytes()
}

const BOX: [f64; 4] = [10.0, 60.0, 10.02, 60.01];

#[test]
fn bad_charts_are_refused_naming_the_feature() {
    let b = Bbox::new(BOX).unwrap();
    let err = |bytes: Vec<u8>| chart_map(&bytes, b, 5.0).unwrap_err().to_string();
    let ok = feature(
        r#""name":"holm""#,
        &format!(
            r#"{{"type":"Polygon","coordinates":[{}]}}"#,
            square(10.01, 60.005, 0.001)
        ),
    );
    let line = feature(
        r#""name":"pier""#,
        r#"{"type":"LineString","coordinates":[[10.0,60.0],[10.01,60.0]]}"#,
    );
    let e = err(collection(&[ok.clone(), line]));
    assert!(
        e.contains("feature 1") && e.contains("pier") && e.contains("LineString"),
        "{e}"
    );
    let open = feature(
        "",
        r#"{"type":"Polygon","coordinates":[[[10.0,60.0],[10.01,60.0],[10.01,60.01],[10.0,60.01]]]}"#,
    );
    let e = err(collection(&[ok.clone(), ok.clone(), open]));
    assert!(e.contains("feature 2") && e.contains("not closed"), "{e}");
    let short = r#"{"type":"Polygon","coordinates":[[[10.0,60.0],[10.01,60.0],[10.0,60.0]]]}"#;
    let e = err(short.as_bytes().to_vec());
    assert!(
        e.contains("the geometry") && e.contains("at least 4"),
        "{e}"
    );
    let off = feature(
        "",
        r#"{"type":"MultiPolygon","coordinates":[[[[10.0,60.0],[10.01,60.0],[10.01,60.01],[10.0,60.0]]],[[[10.0,91.0],[10.01,60.0],[10.01,60.01],[10.0,91.0]]]]}"#,
    );
    let e = err(collection(&[off]));
    assert!(
        e.contains("feature 0, polygon 1") && e.contains("off the globe"),
        "{e}"
    );
    let e = err(b"{\"type\":\"Polygon\",\"coordinates\":[[[10.0,NaN]]]}".to_vec());
    assert!(e.contains("not GeoJSON"), "{e}");
    let none = r#"{"type":"Feature","id":7,"properties":{},"geometry":null}"#;
    let e = err(none.as_bytes().to_vec());
    assert!(
        e.contains("the feature (id 7)") && e.contains("no geometry"),
        "{e}"
    );
    // A collection of geometries (as the geo-maps land files are) is read as its
    // polygons; anything else in it is named.
    let gc = |second: &str| {
        format!(
            r#"{{"type":"GeometryCollection","geometries":[{{"type":"Polygon","coordinates":[{}]}},{second}]}}"#,
            square(10.01, 60.005, 0.001)
        )
        .into_bytes()
    };
    let c = chart_map(
        &gc(&format!(
            r#"{{"type":"MultiPolygon","coordinates":[[{}]]}}"#,
            square(10.005, 60.005, 0.001)
        )),
        b,
        5.0,
    )
    .unwrap();
    assert_eq!(c.polygons, 2);
    let e = err(gc(r#"{"type":"Point","coordinates":[10.0,60.0]}"#));
    assert!(
        e.contains("the geometry, geometry 1") && e.contains("a Point"),
        "{e}"
    );
    let huge = chart_map(
        &collection(&[ok]),
        Bbox::new([10.0, 60.0, 12.0, 62.0]).unwrap(),
        0.5,
    );
    assert!(huge.unwrap_err().to_string().contains("too large"));
}

fn land_at(c: &ChartMap, lon: f64, lat: f64) -> bool {
    !c.map.is_water(c.georef.to_world(lon, lat).unwrap())
}

#[test]
fn holes_islands_in_lakes_and_multipolygons_are_land_and_water_as_drawn() {
    // An island (0.008° wide) with a lake (0.004°) with an islet (0.0016°) in it, as a
    // polygon with a hole and a second polygon; a MultiPolygon of two rocks; the outer
    // ring clockwise and the hole counter-clockwise, the other way round from RFC 7946.
    let hole: Vec<(f64, f64)> = vec![
        (10.004, 60.003),
        (10.004, 60.007),
        (10.008, 60.007),
        (10.008, 60.003),
        (10.004, 60.003),
    ];
    let ring = |pts: &[(f64, f64)]| {
        format!(
            "[{}]",
            pts.iter()
                .map(|(a, b)| format!("[{a},{b}]"))
                .collect::<Vec<_>>()
                .join(",")
        )
    };
    let outer = [
        (10.002, 60.001),
        (10.002, 60.009),
        (10.010, 60.009),
        (10.010, 60.001),
        (10.002, 60.001),
    ];
    let island = format!(
        r#"{{"type":"Polygon","coordinates":[{},{}]}}"#,
        ring(&outer),
        ring(&hole)
    );
    let islet = format!(
        r#"{{"type":"Polygon","coordinates":[{}]}}"#,
        square(10.006, 60.005, 0.0008)
    );
    let rocks = format!(
        r#"{{"type":"MultiPolygon","coordinates":[[{}],[{}]]}}"#,
        square(10.015, 60.003, 0.0005),
        square(10.015, 60.007, 0.0005)
    );
    let bytes = collection(&[
        feature("", &island),
        feature("", &islet),
        feature("", &rocks),
    ]);
    let c = chart_map(&bytes, Bbox::new(BOX).unwrap(), 2.0).unwrap();
    assert_eq!((c.polygons, c.skipped), (4, 0));
    assert!(land_at(&c, 10.003, 60.005), "the island");
    assert!(!land_at(&c, 10.0045, 60.005), "the lake");
    assert!(land_at(&c, 10.006, 60.005), "the islet in the lake");
    assert!(
        land_at(&c, 10.015, 60.003) && land_at(&c, 10.015, 60.007),
        "the rocks"
    );
    assert!(!land_at(&c, 10.015, 60.005), "between the rocks");
    assert!(!land_at(&c, 10.0005, 60.0005), "open water near the corner");
}

#[test]
fn features_across_the_bbox_are_clipped_those_outside_skipped_and_outside_is_land() {
    // A coast covering the bbox's south half and running 5° beyond it each way, a
    // polygon far away, and the bbox's own corners.
    let coast = r#"{"type":"Polygon","coordinates":[[[5.0,55.0],[15.0,55.0],[15.0,60.004],[5.0,60.004],[5.0,55.0]]]}"#;
    let far = format!(
        r#"{{"type":"Polygon","coordinates":[{}]}}"#,
        square(-40.0, 20.0, 1.0)
    );
    let c = chart_map(
        &collection(&[feature("", coast), feature("", &far)]),
        Bbox::new(BOX).unwrap(),
        2.0,
    )
    .unwrap();
    assert_eq!((c.polygons, c.skipped), (1, 1));
    assert!(land_at(&c, 10.01, 60.002) && !land_at(&c, 10.01, 60.007));
    // The envelope's corners beyond the projected bbox are land; just inside it is water.
    let (w, h) = c.georef.size();
    let cells = c.map.rows() * c.map.cols();
    let land = c.map.land().count();
    assert!(
        land > cells / 3 && land < cells * 2 / 3,
        "{land} of {cells}"
    );
    let corner_cells = [Vec2::new(0.5, h - 0.5), Vec2::new(w - 0.5, h - 0.5)];
    for p in corner_cells {
        let (lon, lat) = c.georef.to_lonlat(p).unwrap();
        assert_eq!(
            !c.map.is_water(p),
            !Bbox::new(BOX).unwrap().contains(lon, lat) || lat < 60.004
        );
    }
    assert!(!land_at(&c, 10.0001, 60.0099) && !land_at(&c, 10.0199, 60.0099));
}

/// The map drawn in metres, its land cells turned into lon/lat polygons (one per run of
/// land cells on a row), and read back as a chart: the same cells.
#[test]
fn a_map_drawn_in_metres_and_charted_in_lon_lat_gives_the_same_land_cells() {
    // North and east of Greenwich, and south and west of it.
    for b in [
        [10.30, 63.40, 10.33, 63.41],
        [-70.62, -33.05, -70.59, -33.04],
    ] {
        same_land_cells(Bbox::new(b).unwrap());
    }
}

fn same_land_cells(b: Bbox) {
    let g = Georef::new(b).unwrap();
    let res = 2.0;
    let (rows, cols) = g.grid(res).unwrap();
    // A window of the map, inside the projected bbox, with islands and a mole.
    let (r0, c0, h, w) = (60usize, 60usize, 380usize, 560usize);
    assert!(r0 + h + 40 < rows && c0 + w + 40 < cols, "{rows} x {cols}");
    let drawn = GridMap::from_obstacles(
        w as f64 * res,
        h as f64 * res,
        res,
        &[
            crate::geometry::map::Obstacle::Circle {
                center: Vec2::new(300.0, 400.0),
                radius: 120.0,
            },
            crate::geometry::map::Obstacle::Rect {
                min: Vec2::new(700.0, 0.0),
                max: Vec2::new(760.0, 500.0),
            },
            crate::geometry::map::Obstacle::Polygon {
                points: vec![
                    Vec2::new(900.0, 600.0),
                    Vec2::new(1050.0, 700.0),
                    Vec2::new(980.0, 500.0),
                ],
            },
        ],
    )
    .unwrap();
    // The window's south-west corner in the chart's world frame, on a cell boundary.
    let origin = Vec2::new(c0 as f64 * res, (rows - r0 - h) as f64 * res);
    let mut features = Vec::new();
    for r in 0..h {
        let mut c = 0;
        while c < w {
            if drawn.land()[r * w + c] {
                let start = c;
                while c < w && drawn.land()[r * w + c] {
                    c += 1;
                }
                let y0 = origin.y + (h - r - 1) as f64 * res;
                let (x0, x1) = (origin.x + start as f64 * res, origin.x + c as f64 * res);
                let corners = [(x0, y0), (x1, y0), (x1, y0 + res), (x0, y0 + res), (x0, y0)];
                let ring: Vec<String> = corners
                    .iter()
                    .map(|&(x, y)| {
                        let (lon, lat) = g.to_lonlat(Vec2::new(x, y)).unwrap();
                        format!("[{lon},{lat}]")
                    })
                    .collect();
                features.push(feature(
                    "",
                    &format!(
                        r#"{{"type":"Polygon","coordinates":[[{}]]}}"#,
                        ring.join(",")
                    ),
                ));
            } else {
                c += 1;
            }
        }
    }
    let c = chart_map(&collection(&features), b, res).unwrap();
    assert_eq!((c.map.rows(), c.map.cols()), (rows, cols));
    let mut differ = 0;
    for r in 0..h {
        for col in 0..w {
            differ +=
                usize::from(c.map.land()[(r0 + r) * cols + c0 + col] != drawn.land()[r * w + col]);
        }
    }
    eprintln!(
        "{b:?}: {} land cells drawn, {differ} differ",
        drawn.land().count()
    );
    assert!(drawn.land().count() > 20_000);
    assert_eq!(differ, 0);
}
