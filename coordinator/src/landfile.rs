//! Reading a land chart file for a bbox: a FeatureCollection streamed feature by
//! feature, so that a national coastline is never in memory whole for a harbour.

use std::io::BufReader;
use std::path::Path;

use anyhow::{Context, Result};
use shared::geometry::chart::{read_chart, Bbox, Land};

/// The chart's land that meets `bbox` and how many features were read: a
/// FeatureCollection feature by feature (what misses the bbox is not kept), anything
/// else (a Feature, a geometry: no `features` member) whole.
pub fn read(path: &Path, bbox: &Bbox) -> Result<(Land, usize)> {
    let file = std::fs::File::open(path)
        .with_context(|| format!("cannot read chart {}", path.display()))?;
    let invalid = || format!("invalid chart {}", path.display());
    let reader = BufReader::with_capacity(1 << 16, file);
    let mut de = serde_json::Deserializer::from_reader(reader);
    let mut stream = Stream {
        bbox,
        land: Land::default(),
        read: 0,
        features: false,
        failed: None,
    };
    let parsed =
        serde::de::DeserializeSeed::deserialize(&mut stream, &mut de).and_then(|()| de.end());
    if let Some(e) = stream.failed {
        return Err(e).with_context(invalid);
    }
    if !stream.features {
        // Not a collection (or not GeoJSON: the whole reader says why).
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        let land = read_chart(&bytes, bbox).with_context(invalid)?;
        return Ok((land, 1));
    }
    parsed.with_context(|| format!("{}: after {} features", invalid(), stream.read))?;
    Ok((stream.land, stream.read))
}

/// A FeatureCollection read as it streams in: each feature of `features` is deserialised
/// and added to `land` (or dropped, missing the bbox) before the next is read; every other
/// member (`type`, `bbox`, foreign members), in any order, is skipped.
struct Stream<'a> {
    bbox: &'a Bbox,
    land: Land,
    read: usize,
    /// Whether it had a `features` member.
    features: bool,
    /// The chart's own error (a bad feature), which serde's cannot carry.
    failed: Option<anyhow::Error>,
}

impl<'de> serde::de::DeserializeSeed<'de> for &mut Stream<'_> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de> serde::de::Visitor<'de> for &mut Stream<'_> {
    type Value = ();
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a GeoJSON FeatureCollection")
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        while let Some(key) = map.next_key::<String>()? {
            if key == "features" {
                self.features = true;
                map.next_value_seed(Features(&mut *self))?;
            } else {
                map.next_value::<serde::de::IgnoredAny>()?;
            }
        }
        Ok(())
    }
}

/// The `features` array of a [`Stream`].
struct Features<'s, 'a>(&'s mut Stream<'a>);

impl<'de> serde::de::DeserializeSeed<'de> for Features<'_, '_> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> serde::de::Visitor<'de> for Features<'_, '_> {
    type Value = ();
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("an array of GeoJSON Features")
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        let s = self.0;
        loop {
            let i = s.read;
            let feature = match seq.next_element::<geojson::Feature>() {
                Ok(Some(f)) => f,
                Ok(None) => return Ok(()),
                Err(e) => {
                    return Err(serde::de::Error::custom(format!("feature {i}: {e}")));
                }
            };
            if let Err(e) = s.land.add_feature(Some(i), &feature, s.bbox) {
                // Reading stops here; the caller reports this error, not serde's.
                s.failed = Some(e.into());
                return Err(serde::de::Error::custom("a bad feature"));
            }
            s.read += 1;
        }
    }
}
