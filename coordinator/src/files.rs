//! File input and output of the coordinator: scenario and map loading, CSV, JSON and
//! NumPy `.npy` writers.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use shared::geometry::map::GridMap;
use shared::run::scenario::overrides::{self, Override};
use shared::run::scenario::{MapSpec, Scenario};
use shared::run::world::World;

/// A scenario with its map, loaded from disk.
pub struct Loaded {
    pub scenario: Scenario,
    pub map: GridMap,
}

/// Read and validate a scenario file and build its map (reading the image next to it).
/// The positions are checked against the map once, by `World::prepare`.
pub fn load(path: &Path) -> Result<Loaded> {
    load_with(path, &[])
}

/// [`load`] with `--set` overrides applied to the file's text before it is parsed.
pub fn load_with(path: &Path, sets: &[Override]) -> Result<Loaded> {
    let text = read_with(path, sets)?;
    let mut scenario = parse_with(path, &text, sets)?;
    load_current(path, &mut scenario)?;
    if let MapSpec::Chart {
        path: rel, bbox, ..
    } = &scenario.map
    {
        // Feature by feature: a national coastline is not read whole for a harbour.
        let (land, _) = crate::landfile::read(&resolve(path, rel), bbox)
            .with_context(|| format!("invalid scenario {}: map.chart", path.display()))?;
        let map = scenario
            .build_map_from_land(&land)
            .with_context(|| format!("invalid scenario {}", path.display()))?;
        return Ok(Loaded { scenario, map });
    }
    let image = match map_file(&scenario.map) {
        Some((key, rel)) => {
            let full = resolve(path, rel);
            Some(fs::read(&full).with_context(|| {
                format!(
                    "invalid scenario {}: {key}: cannot read {}",
                    path.display(),
                    full.display()
                )
            })?)
        }
        None => None,
    };
    let map = scenario
        .build_map(image.as_deref())
        .with_context(|| format!("invalid scenario {}", path.display()))?;
    Ok(Loaded { scenario, map })
}

/// The file a map is built from, with its key (`map.image` or `map.chart`), relative to
/// the scenario file; `None` for a map drawn from obstacles.
pub fn map_file(map: &MapSpec) -> Option<(&'static str, &str)> {
    match map {
        MapSpec::Image { path, .. } => Some(("map.image", path)),
        MapSpec::Chart { path, .. } => Some(("map.chart", path)),
        MapSpec::Obstacles { .. } => None,
    }
}

/// The scenario file's text with `sets` applied.
fn read_with(path: &Path, sets: &[Override]) -> Result<String> {
    let text = fs::read_to_string(path)
        .with_context(|| format!("cannot read scenario file {}", path.display()))?;
    overrides::apply(&text, sets).with_context(|| format!("invalid scenario {}", path.display()))
}

/// Parse the (overridden) text of the scenario at `path`; an error names the overrides.
pub fn parse_with(path: &Path, text: &str, sets: &[Override]) -> Result<Scenario> {
    Scenario::parse(text).with_context(|| match sets {
        [] => format!("invalid scenario {}", path.display()),
        _ => format!(
            "invalid scenario {} with {}",
            path.display(),
            sets.iter()
                .map(|s| format!("--set {s}"))
                .collect::<Vec<_>>()
                .join(" ")
        ),
    })
}

/// Read `[environment] current_file`, next to the scenario file, into the scenario; the
/// text read, if there is such a file.
pub fn load_current(path: &Path, scenario: &mut Scenario) -> Result<Option<String>> {
    let Some(rel) = scenario.current_file.clone() else {
        return Ok(None);
    };
    let full = resolve(path, &rel);
    let text = fs::read_to_string(&full).with_context(|| {
        format!(
            "invalid scenario {}: environment.current_file: cannot read {}",
            path.display(),
            full.display()
        )
    })?;
    scenario
        .set_current_csv(&text)
        .with_context(|| format!("invalid scenario {} ({})", path.display(), full.display()))?;
    Ok(Some(text))
}

/// A path in the scenario file, relative to the file's directory.
pub fn resolve(scenario: &Path, rel: &str) -> PathBuf {
    scenario.parent().unwrap_or(Path::new(".")).join(rel)
}

/// Create the output directory.
pub fn out_dir(dir: &Path) -> Result<()> {
    fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output directory {}", dir.display()))
}

/// A run's output directory while the run can still fail before it has launched
/// anything. Dropped without [`OutDir::keep`], it removes what this run created and
/// nothing else: the directory itself (and the parents it made) when it was new, the
/// files and directories the run said it would write ([`OutDir::track`]) when it was
/// there before. An existing `--out` is never emptied, and a directory that holds a
/// file the run does not know of is left in place.
#[derive(Debug)]
pub struct OutDir {
    dir: PathBuf,
    /// The directories `create` made, outermost first.
    made: Vec<PathBuf>,
    /// Paths in the directory that did not exist before this run wrote them.
    created: Vec<PathBuf>,
    kept: bool,
}

impl OutDir {
    /// Create the output directory (and its missing parents).
    pub fn create(dir: &Path) -> Result<Self> {
        let made: Vec<PathBuf> = (dir.ancestors())
            .filter(|a| !a.as_os_str().is_empty())
            .take_while(|a| !a.exists())
            .map(Path::to_path_buf)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect();
        out_dir(dir)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            made,
            created: Vec::new(),
            kept: false,
        })
    }

    /// `name` in the directory, about to be written: unless it exists already, a failed
    /// run removes it (a file, or a directory with what the run wrote in it).
    pub fn track(&mut self, name: impl AsRef<Path>) -> PathBuf {
        let path = self.dir.join(name);
        if !path.exists() && !self.created.contains(&path) {
            self.created.push(path.clone());
        }
        path
    }

    /// The run goes on past its set-up: keep everything.
    pub fn keep(&mut self) {
        self.kept = true;
    }

    /// Remove what this run created, innermost first; what cannot be removed stays.
    fn remove(&self) {
        for p in self.created.iter().rev() {
            let _ = match p.is_dir() {
                true => fs::remove_dir_all(p),
                false => fs::remove_file(p),
            };
        }
        // `remove_dir` removes only an empty directory: nothing the run did not write.
        for d in self.made.iter().rev() {
            let _ = fs::remove_dir(d);
        }
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        if !self.kept {
            self.remove();
        }
    }
}

/// A buffered output file that names itself in errors.
pub struct Output {
    path: PathBuf,
    w: BufWriter<File>,
}

impl Output {
    pub fn create(path: PathBuf) -> Result<Self> {
        let f = File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(Self {
            path,
            w: BufWriter::with_capacity(1 << 16, f),
        })
    }
    pub fn write(&mut self, s: &str) -> Result<()> {
        self.w
            .write_all(s.as_bytes())
            .with_context(|| format!("cannot write {}", self.path.display()))
    }
    pub fn flush(&mut self) -> Result<()> {
        self.w
            .flush()
            .with_context(|| format!("cannot write {}", self.path.display()))
    }
}

/// Write a JSON value, pretty-printed.
pub fn write_json(path: PathBuf, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).context("serialising JSON")?;
    fs::write(&path, text + "\n").with_context(|| format!("cannot write {}", path.display()))
}

/// Write a `rows x cols` grid, cell (r, c) being `at(r, c)`, as a float32 `.npy` array of
/// shape [rows, cols] (image row order), streamed: a harbour map's 64 M cells never sit in
/// memory as a whole.
pub fn write_npy(
    path: PathBuf,
    rows: usize,
    cols: usize,
    at: impl Fn(usize, usize) -> f64,
) -> Result<()> {
    let mut header =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    // Magic (6) + version (2) + length (2) + header + '\n' must be a multiple of 64.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let write = || -> std::io::Result<()> {
        let mut out = BufWriter::new(File::create(&path)?);
        out.write_all(b"\x93NUMPY\x01\x00")?;
        out.write_all(&(header.len() as u16).to_le_bytes())?;
        out.write_all(header.as_bytes())?;
        let mut row = Vec::with_capacity(cols * 4);
        for r in 0..rows {
            row.clear();
            for c in 0..cols {
                row.extend_from_slice(&(at(r, c) as f32).to_le_bytes());
            }
            out.write_all(&row)?;
        }
        out.flush()
    };
    write().with_context(|| format!("cannot write {}", path.display()))
}

/// Say when the leader's path was not planned by the potential field it asked for.
pub fn say_plan(world: &shared::run::world::World) {
    if let Some(why) = &world.path.fallback {
        shoal_io::say!(
            "coordinator: the potential field could not plan the leader's path ({why}); \
             planned with the wavefront instead (planner.method = \"fm\", no local minima)"
        );
    }
}

/// `path.csv`: the leader's timed path at every step, `t,x,y,vx,vy` (and `lat,lon` on a
/// chart's map).
pub fn write_path_csv(out: &Path, s: &Scenario, world: &World) -> Result<()> {
    let timed = &world.path.timed;
    let geo = crate::geo::columns(s);
    let mut text = String::from(match geo {
        Some(_) => "t,x,y,vx,vy,lat,lon\n",
        None => "t,x,y,vx,vy\n",
    });
    let steps = (timed.duration() / s.dt).ceil() as u64 + 1;
    // One cursor along the path for every step, each position kept for the next step's
    // velocity: the same states as `leader_state` at each step on its own.
    let (mut cursor, mut before) = (0, None);
    for k in 0..=steps {
        let st = shared::control::ship::leader_state_after(
            s.leader_id(),
            timed,
            s.dt,
            k,
            before,
            &mut cursor,
        );
        before = Some(st.pos);
        for (i, v) in [st.t, st.pos.x, st.pos.y, st.vel.x, st.vel.y]
            .into_iter()
            .enumerate()
        {
            if i > 0 {
                text.push(',');
            }
            shared::protocol::decimal::push_f64(&mut text, v);
        }
        if let Some(geo) = &geo {
            geo(&mut text, st.pos);
        }
        text.push('\n');
    }
    std::fs::write(out.join("path.csv"), text)
        .with_context(|| format!("cannot write {}", out.join("path.csv").display()))
}

/// `arg` quoted for a POSIX shell where it needs it.
pub fn shell(arg: &str) -> String {
    let plain = !arg.is_empty()
        && arg
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-/:=+@%,".contains(c));
    if plain {
        arg.to_string()
    } else {
        format!("'{}'", arg.replace('\'', "'\\''"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = (fs::read_dir(dir).unwrap())
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_failed_run_removes_the_out_dir_and_parents_it_made() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("runs/today/out");
        let mut out = OutDir::create(&dir).unwrap();
        fs::write(out.track("path.csv"), "t,x,y,vx,vy\n").unwrap();
        let secrets = out.track("secrets");
        fs::create_dir(&secrets).unwrap();
        fs::write(secrets.join("ca.pem"), "pem").unwrap();
        drop(out);
        assert!(names(tmp.path()).is_empty(), "{:?}", names(tmp.path()));
    }

    #[test]
    fn a_failed_run_in_an_existing_out_dir_removes_only_what_it_created() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        fs::write(dir.join("mine.txt"), "keep me").unwrap();
        fs::write(dir.join("agent-1.log"), "an earlier run's log").unwrap();
        let mut out = OutDir::create(dir).unwrap();
        fs::write(out.track("path.csv"), "new").unwrap();
        fs::write(out.track("agent-1.log"), "overwritten, not created").unwrap();
        // Tracked but never written: nothing to remove.
        out.track("agent-2.log");
        drop(out);
        assert_eq!(names(dir), ["agent-1.log", "mine.txt"]);
        assert_eq!(fs::read_to_string(dir.join("mine.txt")).unwrap(), "keep me");
    }

    #[test]
    fn a_new_out_dir_with_a_file_the_run_did_not_write_is_left_in_place() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("out");
        let mut out = OutDir::create(&dir).unwrap();
        fs::write(out.track("path.csv"), "new").unwrap();
        fs::write(dir.join("someone-elses.txt"), "not ours").unwrap();
        drop(out);
        assert_eq!(names(&dir), ["someone-elses.txt"]);
    }

    #[test]
    fn a_kept_out_dir_keeps_everything() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("out");
        let mut out = OutDir::create(&dir).unwrap();
        fs::write(out.track("path.csv"), "new").unwrap();
        out.keep();
        drop(out);
        assert_eq!(names(&dir), ["path.csv"]);
    }

    #[test]
    fn a_scenarios_chart_is_read_feature_by_feature_into_the_map_the_whole_file_gives() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/chart");
        let loaded = load(&root.join("islands.toml")).unwrap();
        let bytes = fs::read(root.join("islands.geojson")).unwrap();
        assert_eq!(loaded.map, loaded.scenario.build_map(Some(&bytes)).unwrap());
        // A missing chart is named, with the scenario.
        let dir = tempfile::tempdir().unwrap();
        let text = fs::read_to_string(root.join("islands.toml")).unwrap();
        fs::write(dir.path().join("s.toml"), text).unwrap();
        let e = format!("{:#}", load(&dir.path().join("s.toml")).err().unwrap());
        assert!(
            e.contains("s.toml") && e.contains("map.chart") && e.contains("islands.geojson"),
            "{e}"
        );
    }

    /// Members in any order (OpenStreetMap extracts put `bbox` first and `type` last),
    /// and a bad feature named by its index as it streams by.
    #[test]
    fn a_streamed_chart_takes_its_members_in_any_order_and_names_a_bad_feature() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/chart");
        let text = fs::read_to_string(root.join("islands.toml")).unwrap();
        let chart: serde_json::Value =
            serde_json::from_slice(&fs::read(root.join("islands.geojson")).unwrap()).unwrap();
        let features = chart["features"].clone();
        let dir = tempfile::tempdir().unwrap();
        fs::write(dir.path().join("s.toml"), &text).unwrap();
        let write = |features: &serde_json::Value| {
            let body = format!(
                "{{\"bbox\": [10.3, 63.43, 10.33, 63.44], \"features\": {features}, \
                 \"name\": \"x\", \"type\": \"FeatureCollection\"}}"
            );
            fs::write(dir.path().join("islands.geojson"), body).unwrap();
        };
        write(&features);
        let streamed = load(&dir.path().join("s.toml")).unwrap();
        let whole = load(&root.join("islands.toml")).unwrap();
        assert_eq!(streamed.map, whole.map);
        let mut bad = features.clone();
        bad[1]["geometry"] = serde_json::json!({"type": "LineString", "coordinates": [[10.31, 63.435], [10.32, 63.436]]});
        write(&bad);
        let e = format!("{:#}", load(&dir.path().join("s.toml")).err().unwrap());
        assert!(e.contains("feature 1") && e.contains("LineString"), "{e}");
    }
}
